"""Tests of the robot description (uam_core.urdf) against config/uam.yaml and the model.

The robot description (uam_core.urdf): the URDF parses, says what config/uam.yaml says,
and the Pinocchio model built from it is today's hand-built model.
"""

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import uam_fork
from conftest import ROOT
from uam_core import urdf
from uam_core.model import PhysicalParams, UamModel


@pytest.fixture
def phys(load):
    return PhysicalParams.from_params(load())


def _floats(text):
    return tuple(float(x) for x in text.split())


def _by_name(root, tag):
    return {e.get('name'): e for e in root.findall(tag)}


def test_urdf_is_the_configured_vehicle(load):
    p = load()
    root = ET.fromstring(urdf.robot_description(PhysicalParams.from_params(p)))
    links, joints = _by_name(root, 'link'), _by_name(root, 'joint')
    assert set(links) == {'base_link', 'rotor1', 'rotor2', 'rotor3', 'rotor4', 'link1', 'link2',
                          'end_effector'}
    # the UAV body: mass and inertia at its centre of mass
    body = links['base_link'].find('inertial')
    assert float(body.find('mass').get('value')) == p['uav.mass']
    inert = body.find('inertia')
    assert tuple(float(inert.get(k)) for k in ('ixx', 'iyy', 'izz')) == tuple(p['uav.inertia'])
    assert [float(inert.get(k)) for k in ('ixy', 'ixz', 'iyz')] == [0.0, 0.0, 0.0]
    # the links: rods of the configured mass with the configured inertia about their joint
    m, L = p['arm.link_mass'], p['arm.link_length']
    for name in ('link1', 'link2'):
        inertial = links[name].find('inertial')
        assert float(inertial.find('mass').get('value')) == m
        com = _floats(inertial.find('origin').get('xyz'))
        assert com == pytest.approx([0.0, 0.0, -L / 2], abs=1e-15)
        inert = inertial.find('inertia')
        assert float(inert.get('ixx')) + m * (L / 2) ** 2 == pytest.approx(
            p['arm.link_inertia_joint'], rel=1e-12)
        assert float(inert.get('iyy')) == float(inert.get('ixx'))
        assert float(inert.get('izz')) == pytest.approx(p['arm.link_inertia_axial'], abs=1e-15)
    # joints: names as /uam/joint_states has them, axes, places, limits
    from uam_runtime import topics
    q1, q2 = joints['q1'], joints['q2']
    assert [j for j in joints if joints[j].get('type') == 'revolute'] == list(topics.JOINTS)
    assert (q1.find('parent').get('link'), q1.find('child').get('link')) == ('base_link', 'link1')
    assert (q2.find('parent').get('link'), q2.find('child').get('link')) == ('link1', 'link2')
    assert _floats(q1.find('axis').get('xyz')) == tuple(p['arm.joint1_axis'])
    assert _floats(q2.find('axis').get('xyz')) == tuple(p['arm.joint2_axis'])
    assert _floats(q1.find('origin').get('xyz')) == tuple(p['arm.base_offset'])
    assert _floats(q2.find('origin').get('xyz')) == pytest.approx([0.0, 0.0, -L])
    for j in (q1, q2):
        lim = j.find('limit')
        assert (float(lim.get('lower')), float(lim.get('upper'))) == (-math.pi, math.pi)
        assert float(lim.get('effort')) > 0 and float(lim.get('velocity')) > 0
    ee = joints['end_effector_mount']
    assert ee.get('type') == 'fixed' and ee.find('parent').get('link') == 'link2'
    assert _floats(ee.find('origin').get('xyz')) == pytest.approx([0.0, 0.0, -L])
    # rotors where the mixer has them ('+': 1 on +x, 2 on +y, 3 on -x, 4 on -y)
    assert [r for r in links if r.startswith('rotor')] == list(topics.ROTORS)
    arm_len = p['uav.rotor_arm_length']
    for i, xy in enumerate(((arm_len, 0), (0, arm_len), (-arm_len, 0), (0, -arm_len))):
        mount = joints[f'rotor_mount{i + 1}']
        assert mount.get('type') == 'fixed' and mount.find('child').get('link') == f'rotor{i + 1}'
        assert _floats(mount.find('origin').get('xyz')) == pytest.approx([*xy, 0.0], abs=1e-15)
        # its arm: a cylinder from the centre of mass to the rotor
        arm = next(v for v in links['base_link'].findall('visual')
                   if v.get('name') == f'rotor_arm{i + 1}')
        R = pin.rpy.rpyToMatrix(*_floats(arm.find('origin').get('rpy')))
        np.testing.assert_allclose(R[:, 2] * arm_len, [*xy, 0.0], atol=1e-12)
        np.testing.assert_allclose(_floats(arm.find('origin').get('xyz')),
                                   [xy[0] / 2, xy[1] / 2, 0], atol=1e-15)
        assert float(arm.find('geometry/cylinder').get('length')) == arm_len
    # display geometry: simple shapes only, every visual's material defined
    shapes = {g.tag for g in root.iter('geometry') for g in g}
    assert shapes == {'box', 'cylinder', 'sphere'}
    materials = {m.get('name') for m in root.findall('material')}
    assert {m.get('name') for m in root.iter('material') if m.find('color') is None} <= materials
    # only the UAV and the two links have mass
    assert {n for n, e in links.items() if e.find('inertial') is not None} == {
        'base_link', 'link1', 'link2'}


def test_rod_visual_lies_along_the_link(phys):
    tilted = dataclasses.replace(phys, arm=dataclasses.replace(phys.arm,
                                                               link_direction=(0.3, -0.2, -1.0)))
    root = ET.fromstring(urdf.robot_description(tilted))
    d = urdf.unit(tilted.arm.link_direction, 'd')
    for name in ('link1', 'link2'):
        vis = _by_name(root, 'link')[name].find('visual')
        r, p_, y = _floats(vis.find('origin').get('rpy'))
        R = pin.rpy.rpyToMatrix(r, p_, y)
        np.testing.assert_allclose(R[:, 2], d, atol=1e-12)  # the cylinder's axis is z
        np.testing.assert_allclose(_floats(vis.find('origin').get('xyz')),
                                   d * tilted.arm.link_length / 2, atol=1e-15)


def _models(phys, **kw):
    return UamModel(phys, source='hand', **kw), UamModel(phys, source='urdf', **kw)


def _compare(a, b, rng, tol, n=200):
    """Return the largest relative differences between models a and b at n random states.

    Largest difference of the mass matrix and of ABA (and of the end-effector pose)
    between models a and b at n random states, relative to the values' size.
    """
    A, B = a.pin, b.pin
    da, db = a.data(), b.data()
    worst = 0.0
    for _ in range(n):
        q, v, tau = rng.normal(size=A.nq), rng.normal(size=A.nv), rng.normal(size=A.nv) * 3
        Ma, Mb = pin.crba(A, da, q), pin.crba(B, db, q)
        Ma, Mb = np.triu(Ma), np.triu(Mb)  # crba fills the upper triangle
        aa, ab = pin.aba(A, da, q, v, tau), pin.aba(B, db, q, v, tau)
        pin.framesForwardKinematics(A, da, q)
        pin.framesForwardKinematics(B, db, q)
        fa, fb = da.oMf[a.ee_frame].homogeneous, db.oMf[b.ee_frame].homogeneous
        for x, y in ((Ma, Mb), (aa, ab), (fa, fb)):
            worst = max(worst, np.abs(x - y).max() / max(1.0, np.abs(x).max()))
    assert worst <= tol
    return worst


@pytest.mark.parametrize('kw', [{}, {'payload_mass': 0.13}, {'lock_arm': True},
                                {'uav_body': False}, {'lock_arm': True, 'payload_mass': 0.1}],
                         ids=['nominal', 'payload', 'locked', 'arm_only', 'locked_payload'])
def test_model_from_urdf_is_todays_model(phys, kw):
    a, b = _models(phys, **kw)
    A, B = a.pin, b.pin
    assert (A.nq, A.nv, A.njoints) == (B.nq, B.nv, B.njoints)
    assert [j.shortname() for j in A.joints] == [j.shortname() for j in B.joints]
    assert list(A.parents) == list(B.parents)
    assert a.body_joint == b.body_joint and a.total_mass == b.total_mass
    assert np.array_equal(A.gravity.vector, B.gravity.vector)
    # the same numbers, not only close ones: the plant's trajectories stay bit for bit
    for x, y in zip(A.inertias, B.inertias):
        assert np.array_equal(x.toDynamicParameters(), y.toDynamicParameters())
    for x, y in zip(A.jointPlacements, B.jointPlacements):
        assert np.array_equal(x.homogeneous, y.homogeneous)
    assert _compare(a, b, np.random.default_rng(7), tol=0.0) == 0.0


def test_model_from_urdf_with_other_geometry(phys):
    """Unaligned axes, a tilted link and a base offset: the models agree to rounding.

    Unaligned joint axes, a tilted link and a base offset: Pinocchio renormalises the
    axis it parses, so here the models agree to rounding (1e-12 relative).
    """
    other = dataclasses.replace(phys, arm=dataclasses.replace(
        phys.arm, joint1_axis=(0.0, 2.0, 2.0), joint2_axis=(1.0, 0.1, 0.0),
        link_direction=(0.3, 0.1, -1.0), base_offset=(0.01, 0.02, -0.05)))
    for kw in ({}, {'payload_mass': 0.2}):
        a, b = _models(other, **kw)
        assert _arm_joint_types(b) == ['RevoluteUnaligned', 'RevoluteUnaligned']
        _compare(a, b, np.random.default_rng(3), tol=1e-12)


def _arm_joint_types(model):
    return [model.pin.joints[model.pin.getJointId(j)].shortname().replace('JointModel', '')
            for j in urdf.JOINTS]


def test_plant_uses_the_urdf_model(load):
    from uam_core.mission import Rates
    from uam_core.plant import make_plant
    p = load()
    plant = make_plant('multibody', PhysicalParams.from_params(p),
                       period=Rates.from_params(p).physics_period)
    assert plant.model.source == 'urdf'
    assert [plant.model.pin.names[i] for i in range(1, 9)] == [
        'x', 'y', 'z', 'psi', 'theta', 'phi', 'q1', 'q2']


def test_bad_geometry_and_source_are_refused(phys):
    with pytest.raises(ValueError, match='arm.joint2_axis'):
        urdf.robot_description(dataclasses.replace(
            phys, arm=dataclasses.replace(phys.arm, joint2_axis=(0.0, 0.0, 0.0))))
    with pytest.raises(ValueError, match='model source'):
        UamModel(phys, source='mesh')


def uam_command(*args):
    """`uam ARGS` from the sources as a user runs it (uam_tools.entry), captured."""
    env = {'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_runtime:{ROOT}/src/uam_tools',
           'PATH': '/usr/bin:/bin'}
    return uam_fork.run(args, cwd=ROOT, env=env, timeout=300)  # a child of its server


def test_uam_urdf_prints_it_and_takes_params_files(tmp_path, phys):
    r = uam_command('urdf')
    assert r.returncode == 0, r.stderr
    assert r.stdout == urdf.robot_description(phys)
    pin.buildModelFromXML(r.stdout)  # parses
    extra = tmp_path / 'longer.yaml'
    extra.write_text('/**:\n  ros__parameters:\n    arm: {link_length: 0.3, '
                     'link_inertia_joint: 0.004}\n    helix: {radius: 1.0}\n')
    r = uam_command('urdf', '--params-file', str(extra))
    assert r.returncode == 0, r.stderr
    joints = _by_name(ET.fromstring(r.stdout), 'joint')
    assert _floats(joints['q2'].find('origin').get('xyz')) == pytest.approx([0.0, 0.0, -0.3])
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    arm: {link_length: -1.0}\n')
    for args, msg in ((('--params-file', str(bad)), 'arm.link_length'),
                      (('--params-file', str(tmp_path / 'none.yaml')), 'no such file')):
        r = uam_command('urdf', *args)
        assert r.returncode == 2 and r.stdout == ''
        assert len(r.stderr.strip().splitlines()) == 1 and msg in r.stderr, r.stderr


# The URDF's element kinds and the attributes the URDF format requires of each shape.
_SHAPE_ATTRIBUTES = {'box': {'size'}, 'cylinder': {'radius', 'length'}, 'sphere': {'radius'}}
# A vehicle other than the configured one: another rotor arm and link length (with a link
# inertia that stays physical), so that a size fixed to one configuration shows.
_OTHER = {'uav.rotor_arm_length': 0.4, 'arm.link_length': 0.3, 'arm.link_inertia_joint': 0.004}


def _shape(visual):
    """(tag, {attribute: floats}) of a visual's one geometry, checked against the URDF format."""
    shapes = list(visual.find('geometry'))
    assert len(shapes) == 1, [s.tag for s in shapes]
    shape = shapes[0]
    assert set(shape.attrib) == _SHAPE_ATTRIBUTES[shape.tag], (shape.tag, shape.attrib)
    return shape.tag, {k: _floats(v) for k, v in shape.attrib.items()}


def _display(p):
    """The drawn parts of the vehicle of parameters p: {part: (visual, shape, sizes)}."""
    root = ET.fromstring(urdf.robot_description(PhysicalParams.from_params(p)))
    links = _by_name(root, 'link')
    parts = {}
    body_visuals = links['base_link'].findall('visual')
    # the body: one box and four cylinders, the rotor arms (named as the existing test finds them)
    boxes = [v for v in body_visuals if _shape(v)[0] == 'box']
    assert len(boxes) == 1
    parts['body'] = boxes[0]
    for i in range(1, 5):
        parts[f'arm{i}'] = next(v for v in body_visuals if v.get('name') == f'rotor_arm{i}')
        parts[f'disc{i}'], = links[f'rotor{i}'].findall('visual')
    for name in ('link1', 'link2', 'end_effector'):
        parts[name], = links[name].findall('visual')
    return {k: (v, *_shape(v)) for k, v in parts.items()}


@pytest.mark.parametrize('overrides', [{}, _OTHER], ids=['configured', 'other'])
def test_display_geometry_has_the_documented_shapes_and_sizes(load, overrides):
    """The display shapes and sizes docs/visualization.md states, for any vehicle.

    Body box 0.4 x 0.4 x 0.16 and rotor disc radius 0.4, both times uav.rotor_arm_length;
    rotor-arm cylinders of that length; each link a cylinder of radius L/25 and length L;
    the end-effector sphere of radius L/10; every shape with the attributes URDF requires.
    """
    p = load(**overrides)
    parts = _display(p)
    l, L = p['uav.rotor_arm_length'], p['arm.link_length']
    expected = {'body': ('box', {'size': (0.4 * l, 0.4 * l, 0.16 * l)}),
                'end_effector': ('sphere', {'radius': (L / 10,)})}
    for i in range(1, 5):
        expected[f'disc{i}'] = ('cylinder', {'radius': (0.4 * l,)})
        expected[f'arm{i}'] = ('cylinder', {'length': (l,)})
    for name in ('link1', 'link2'):
        expected[name] = ('cylinder', {'radius': (L / 25,), 'length': (L,)})
    for part, (tag, sizes) in expected.items():
        _, got_tag, got = parts[part]
        assert got_tag == tag, part
        for k, v in sizes.items():
            assert got[k] == pytest.approx(v, rel=1e-12), (part, k)


def test_vehicle_display_scales_with_the_rotor_arm_length(load):
    """The UAV's drawing (body, rotor arms, discs) is sized from uav.rotor_arm_length alone.

    The module's promise: the display geometry is sized from the rotor arm length. So a
    vehicle with a longer rotor arm is the same drawing scaled: every size and offset of
    the body, arm and disc visuals in the ratio of the two arm lengths.
    """
    a, b = load(), load(**_OTHER)
    ratio = b['uav.rotor_arm_length'] / a['uav.rotor_arm_length']
    pa, pb = _display(a), _display(b)
    for part in ('body', *(f'{k}{i}' for k in ('arm', 'disc') for i in range(1, 5))):
        (va, _, sa), (vb, _, sb) = pa[part], pb[part]
        for k in sa:
            assert sb[k] == pytest.approx(np.multiply(sa[k], ratio), rel=1e-12), (part, k)
        xa, xb = (_floats(v.find('origin').get('xyz')) for v in (va, vb))
        assert xb == pytest.approx(np.multiply(xa, ratio), rel=1e-12, abs=1e-15), part
        # orientations do not scale
        assert va.find('origin').get('rpy') == vb.find('origin').get('rpy'), part


@pytest.mark.parametrize('overrides', [{}, _OTHER], ids=['configured', 'other'])
def test_rotor_arms_are_rods_and_discs_sit_on_their_ends(load, overrides):
    """Rotor arms are rods and each rotor's disc is a flat disc drawn at its rotor.

    docs/visualization.md: 'four rotor-arm cylinders' and 'a disc' per rotor. An arm is
    longer than it is thick; a disc is thinner than its radius, horizontal in the body
    frame, centred on the rotor's axis, and sits on the arm's end: above the arm (clear of
    its cylinder) and no further from the rotor than its own radius.
    """
    parts = _display(load(**overrides))
    for i in range(1, 5):
        _, _, arm = parts[f'arm{i}']
        disc_visual, _, disc = parts[f'disc{i}']
        (arm_r,), (arm_len,) = arm['radius'], arm['length']
        assert 2 * arm_r < arm_len
        (r,), (h,) = disc['radius'], disc['length']
        assert h < r
        x, y, z = _floats(disc_visual.find('origin').get('xyz'))
        assert (x, y) == (0.0, 0.0)
        assert _floats(disc_visual.find('origin').get('rpy')) == (0.0, 0.0, 0.0)
        # the arm's cylinder is centred on the rotor's height (z = 0 of rotor and body)
        assert arm_r < z - h / 2 and z < r


def _rgba(material):
    colours = material.findall('color')
    assert len(colours) == 1, material.get('name')
    rgba = _floats(colours[0].get('rgba'))
    assert len(rgba) == 4 and all(0.0 <= c <= 1.0 for c in rgba), rgba
    return rgba


def _red(rgba):
    r, g, b, _ = rgba
    return r >= 0.5 and r > 2 * max(g, b)


def test_every_visual_has_a_defined_colour_and_only_the_front_rotor_is_red(load):
    """Each visual names one of the robot's materials, each a colour; rotor 1 alone is red.

    A URDF material is defined once under <robot> with its <color rgba>, and a visual
    refers to it by name. docs/visualization.md: rotor 1, the front one, is red (so the
    heading shows in a viewer); the other rotors are not.
    """
    root = ET.fromstring(urdf.robot_description(PhysicalParams.from_params(load())))
    colours = {m.get('name'): _rgba(m) for m in root.findall('material')}
    visuals = list(root.iter('visual'))
    assert visuals
    for v in visuals:
        materials = v.findall('material')
        assert len(materials) == 1 and materials[0].get('name') in colours, v.get('name')
    parts = _display(load())
    disc_colours = [colours[parts[f'disc{i}'][0].find('material').get('name')]
                    for i in range(1, 5)]
    assert [_red(c) for c in disc_colours] == [True, False, False, False]


def test_numbers_are_shortest_repr_without_negative_zero(phys):
    """Every number in the URDF is Python's shortest round-trip repr and none is '-0.0'.

    The module's promise: numbers are written as repr, so a parser reads back the very
    floats; and no zero is written signed (a rotation taking z onto -z has a -0.0 pitch).
    """
    root = ET.fromstring(urdf.robot_description(phys))
    textual = {'name', 'type', 'link'}  # the attributes that are names, not numbers
    numbers = [t for e in root.iter() for k, v in e.attrib.items() if k not in textual
               for t in v.split()]
    assert len(numbers) > 100
    for t in numbers:
        assert t == repr(float(t)) and t != '-0.0', t


def test_description_text_is_indented_markup_only(phys):
    """The URDF text: the XML declaration, then elements only, indented two spaces a level.

    URDF keeps all data in attributes, so no element has text but the indentation.
    """
    text = urdf.robot_description(phys)
    lines = text.splitlines()
    assert lines[0] == '<?xml version="1.0" encoding="utf-8"?>'
    assert lines[1].startswith('<robot ') and lines[-1] == '</robot>'
    for e in ET.fromstring(text).iter():
        assert not (e.text or '').strip() and not (e.tail or '').strip(), e.tag
    # robot > link > visual > geometry > shape: four levels below <robot>
    depths = {len(s) - len(s.lstrip(' ')) for s in lines[2:-1]}
    assert depths == {2, 4, 6, 8}


@pytest.mark.parametrize('direction', [(0.0, 0.0, 1.0), (0.0, 0.0, -1.0)], ids=['up', 'down'])
def test_rod_visual_lies_along_a_vertical_link(phys, direction):
    """A link straight up or down (the configured one is down): its rod points along it.

    The cylinder's axis (z of the visual's rpy) is arm.link_direction, as for a tilted link.
    """
    vertical = dataclasses.replace(phys, arm=dataclasses.replace(phys.arm,
                                                                 link_direction=direction))
    root = ET.fromstring(urdf.robot_description(vertical))
    for name in ('link1', 'link2'):
        vis = _by_name(root, 'link')[name].find('visual')
        R = pin.rpy.rpyToMatrix(*_floats(vis.find('origin').get('rpy')))
        np.testing.assert_allclose(R[:, 2], direction, atol=1e-12)


def test_urdf_element_has_the_uav_body_unless_asked_not_to(phys):
    """urdf_element gives base_link the UAV's inertial by default, none with uav_inertial=False."""
    body = _by_name(urdf.urdf_element(phys), 'link')['base_link'].find('inertial')
    assert float(body.find('mass').get('value')) == phys.uav.mass
    bare = _by_name(urdf.urdf_element(phys, uav_inertial=False), 'link')['base_link']
    assert bare.find('inertial') is None


def test_documented_thresholds_of_axes_and_link_inertia(phys):
    """The limits the docstrings state: |v| < 1e-9 refused, and an inertia about the CoM <= 0.

    unit accepts a vector of norm exactly 1e-9; rod_inertia refuses a link whose inertia
    about its joint is exactly m (L/2)^2 (no inertia left about its centre of mass).
    """
    assert np.array_equal(urdf.unit((1e-9, 0.0, 0.0), 'v'), [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='zero'):
        urdf.unit((0.9e-9, 0.0, 0.0), 'v')
    m, L = phys.arm.link_mass, phys.arm.link_length
    d = np.array([0.0, 0.0, -1.0])
    with pytest.raises(ValueError, match='arm.link_inertia_joint'):
        urdf.rod_inertia(m, L, m * (L / 2) ** 2, 1e-6, d)
    urdf.rod_inertia(m, L, m * (L / 2) ** 2 * (1 + 1e-9), 1e-6, d)  # just above: a link
