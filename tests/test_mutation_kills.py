"""What the mutants that survived scripts/mutation.sh changed, pinned (issue 14).

Each test checks a behaviour the other fast unit tests left free: the codecs on layouts
other than the graph's own (long sequences, empty and non-UTF-8 names, stamps past one
second, truncated strings), the helpers that run once at import (decoders' cache,
readers' error wrapper) called again here, and the parts of uam_core that only the
integration tests reached. tests/MUTATION_SURVIVORS.md lists what still survives, and why.
"""

from __future__ import annotations

import math
import os
import struct

import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from uam_runtime import cdr, wire  # noqa: E402

NS = 7_250_000_003  # a stamp past one second: sec 7, nanosec 250000003


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


# -- codecs: writing ---------------------------------------------------------------------

def test_template_stamps_and_long_sequences_read_back_by_rclpy():
    """Template stamps and long sequences read back by rclpy.

    A stamp is split at 10^9 ns; a block of ten or more doubles (no precompiled struct)
    and a one-element sequence are slots like any other; the frame is empty by default.
    """
    from sensor_msgs.msg import JointState

    names = [f'j{i}' for i in range(12)]
    for n in (1, 9, 10, 12):
        t = cdr.joint_state(names[:n], position=n)
        values = tuple(0.5 * i - 1.0 for i in range(n))
        m = deserialize_message(t.encode(NS, values), JointState)
        assert _stamp(m) == NS and m.header.frame_id == ''
        assert list(m.name) == names[:n] and tuple(m.position) == values
        assert t.match(t.encode(NS, values)) == (NS, [values])


def test_world_force_and_diagnostics_carry_every_component_and_the_stamp():
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped

    m = deserialize_message(wire.Wire().world_force((1.0, 2.0, 3.0), NS), WrenchStamped)
    assert _stamp(m) == NS
    assert (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z) == (1.0, 2.0, 3.0)
    tree = {'header': {'stamp': {'sec': 7, 'nanosec': 250_000_003}, 'frame_id': 'f'},
            'status': [{'level': 1, 'name': 'n', 'message': 'm', 'hardware_id': 'h',
                        'values': [{'key': 'k', 'value': 'v'}]}]}
    d = deserialize_message(wire.diagnostics_bytes(tree), DiagnosticArray)
    assert _stamp(d) == NS and d.header.frame_id == 'f'
    assert d.status[0].values[0].key == 'k' and d.status[0].name == 'n'
    assert cdr.stamp_ns(wire.diagnostics_bytes(tree)) == NS


# -- codecs: reading ---------------------------------------------------------------------

def test_readers_take_long_sequences_empty_and_undecodable_names():
    """Readers take long sequences empty and undecodable names.

    A reader takes any valid layout: more than ten values in a sequence, an empty name
    before others (its NUL is skipped), a name that is not UTF-8 (replaced, not refused).
    """
    from sensor_msgs.msg import JointState

    pos = [0.25 * i for i in range(12)]
    data = serialize_message(JointState(name=['', 'b', 'c'], position=pos,
                                        velocity=[1.0] * 10, effort=[2.0] * 9))
    ns, names, p, v, e = cdr.read_joint_state(data)
    assert names == ('', 'b', 'c') and list(p) == pos
    assert list(v) == [1.0] * 10 and list(e) == [2.0] * 9
    raw = bytearray(serialize_message(JointState(name=['ab'], position=[1.0])))
    at = raw.index(b'ab\x00')
    raw[at:at + 2] = b'\xff\xfe'
    assert cdr.read_joint_state(bytes(raw))[1] == ('\ufffd\ufffd',)


def test_a_string_longer_than_the_message_is_refused():
    from sensor_msgs.msg import JointState

    raw = bytearray(serialize_message(JointState(name=['abc'])))
    at = raw.index(b'abc\x00') - 4
    raw[at:at + 4] = (1000).to_bytes(4, 'little')
    with pytest.raises(ValueError, match='exceeds'):
        cdr.read_joint_state(bytes(raw))


def test_the_graphs_own_layouts_decode_by_their_fast_path():
    """Bytes the graph's Wire writes are read by Template.match (the same values)."""
    w = wire.Wire()
    assert wire.effort_cmd_from_bytes(w.effort_cmd((1.5, -2.0), NS)).tolist() == [1.5, -2.0]
    assert wire.wrench_cmd_from_bytes(w.wrench_cmd((20.0, 0.1, -0.2, 0.3), NS)).tolist() == \
        [20.0, 0.1, -0.2, 0.3]


def test_references_keep_their_time_and_a_nan_kappa():
    from uam_core.signals import References

    ref = References(0.25, np.arange(6.0), np.arange(6.0) + 1, np.arange(6.0) + 2,
                     np.zeros(6))
    back = wire.refs_from_bytes(0.25, *wire.Wire().refs(ref, NS))
    assert back.t == 0.25
    assert back.kappa_d.dtype == float and back.kappa_d.shape == (6,)
    assert np.isnan(back.kappa_d).all()


def test_decoded_once_caches_the_last_object_only():
    calls = []

    def decode(data):
        """Return the doc."""
        calls.append(data)
        return ('out', data)
    once = wire._decoded_once(decode)
    assert once.__name__ == 'decode' and once.__doc__ == 'Return the doc.'
    a, b = bytes([1, 2]), bytes([3, 4])
    assert once(a) == ('out', a) and once(a) == ('out', a)
    assert len(calls) == 1
    assert once(b) == ('out', b) and once(a) == ('out', a)
    assert calls == [a, b, a]


def test_reader_wrapper_reads_from_the_payload_and_turns_struct_errors_into_value_error():
    def first_u32(r):
        """Return the doc."""
        return r.u32()
    read = cdr._reader(first_u32)
    assert read.__name__ == 'first_u32' and read.__doc__ == 'Return the doc.'
    assert read(b'\x00\x01\x00\x00' + struct.pack('<I', 42) + bytes(8)) == 42

    def past_the_end(r):
        r.o = len(r.b)
        return r.u32()
    with pytest.raises(ValueError, match='truncated'):
        cdr._reader(past_the_end)(b'\x00\x01\x00\x00' + bytes(8))


def test_a_lateral_force_of_nan_is_refused():
    from geometry_msgs.msg import WrenchStamped

    m = WrenchStamped()
    m.wrench.force.z, m.wrench.force.y = 20.0, math.nan
    with pytest.raises(ValueError, match='lateral'):
        wire.wrench_cmd_from_bytes(serialize_message(m))


def test_template_match_reads_its_own_layout_only():
    t = wire.Wire()._wrench
    data = t.encode(NS, (0.0, 0.0, 20.0, 0.1, 0.2, 0.3))
    assert t.match(data) == (NS, [(0.0, 0.0, 20.0, 0.1, 0.2, 0.3)])
    other = bytearray(data)
    other[13] ^= 0xFF  # a byte of the frame id
    assert t.match(bytes(other)) is None and t.match(data + bytes(8)) is None
    other = bytearray(data)
    other[0] = 1  # the encapsulation's first byte: another representation
    assert t.match(bytes(other)) is None


def test_malformed_effort_and_arm_reference_name_the_reason():
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    w = wire.Wire()
    with pytest.raises(ValueError, match='non-finite effort'):
        wire.effort_cmd_from_bytes(w.effort_cmd((math.nan, 0.0), NS))
    arm = JointTrajectory(joint_names=['q1', 'q2'],
                          points=[JointTrajectoryPoint(positions=[0.1], velocities=[0.3],
                                                       accelerations=[0.5])])
    with pytest.raises(ValueError, match='arm reference needs one point with 2 positions'):
        wire.refs_from_bytes(0.0, None, serialize_message(arm))
    assert cdr.read_joint_state(serialize_message(JointState()))[1] == ()


# -- uam_core ----------------------------------------------------------------------------

def test_reference_configuration_of_integer_configurations_is_float():
    from uam_core import error_split

    q = np.arange(8)[None, :]  # integers, as a hand-written configuration may be
    zeta_r = np.array([[0.5, 1.5, 2.5, 0.25, 0.75, -0.5]])
    np.testing.assert_array_equal(error_split.reference_configuration(q, zeta_r),
                                  [[0.5, 1.5, 2.5, 0.25, 4.0, 5.0, 0.75, -0.5]])


@pytest.fixture
def kin(load):
    from uam_core.kinematics import Kinematics
    from uam_core.model import PhysicalParams, UamModel
    return Kinematics(UamModel(PhysicalParams.from_params(load())))


def test_split_takes_integer_inputs_and_refuses_each_wrong_shape(kin):
    from uam_core import error_split

    q = [[0, 0, 1, 0, 0, 0, 0, 0]]
    q_ref = [[0, 0, 1, 1, 0, 0, 0, 0]]
    p_des = [[0, 0, 1]]
    ints = error_split.split_position_error(kin, q, q_ref, p_des)
    floats = error_split.split_position_error(kin, np.array(q, float), np.array(q_ref, float),
                                              np.array(p_des, float))
    assert set(ints) == {*error_split.PARTS, 'total', 'residual'}
    for k in ints:
        np.testing.assert_array_equal(ints[k], floats[k])
    good = (np.zeros((2, 8)), np.zeros((2, 8)), np.zeros((2, 3)))
    for i, bad in ((0, np.zeros((2, 7))), (1, np.zeros((3, 8))), (2, np.zeros((2, 2)))):
        args = list(good)
        args[i] = bad
        with pytest.raises(ValueError, match=r'expected q, q_ref N x 8 and p_des N x 3, got'):
            error_split.split_position_error(kin, *args)


def _parts(scale, n=40, seed=8):
    from uam_core import error_split
    rng = np.random.default_rng(seed)
    parts = {k: scale * rng.normal(size=(n, 3)) for k in (*error_split.PARTS, 'residual')}
    parts['total'] = sum(parts.values())
    return parts


def test_summary_of_small_zero_and_empty_errors():
    """Summary of small zero and empty errors.

    Errors of millimetres (MSE far below 1) have shares and a relative residual; a zero
    error or no samples give NaN without a warning; the UAV position part is split into its
    horizontal and vertical RMS.
    """
    import warnings
    from uam_core import error_split

    parts = _parts(1e-3)
    s = error_split.summarise(parts)
    assert math.isclose(sum(s['share'][k] for k in (*error_split.PARTS, 'residual')), 1.0,
                        rel_tol=1e-12)
    assert math.isclose(s['relative_residual'], s['rms']['residual'] / s['rms']['total'])
    pos = parts['uav_position']
    assert math.isclose(s['uav_position_rms']['xy'],
                        math.sqrt(np.mean(pos[:, 0] ** 2 + pos[:, 1] ** 2)))
    assert math.isclose(s['uav_position_rms']['z'], math.sqrt(np.mean(pos[:, 2] ** 2)))
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        zero = error_split.summarise({k: np.zeros((5, 3)) for k in parts})
        empty = error_split.summarise({k: np.zeros((0, 3)) for k in parts})
    assert zero['rms']['total'] == 0.0 and zero['samples'] == 5
    assert all(math.isnan(v) for v in zero['share'].values())
    assert math.isnan(zero['relative_residual'])
    assert empty['samples'] == 0
    for figure in (empty['rms'], empty['share'], empty['uav_position_rms']):
        assert all(math.isnan(v) for v in figure.values())
    assert math.isnan(empty['relative_residual'])


def test_split_table_names_each_source():
    from uam_core import error_split

    s = error_split.summarise(_parts(1e-2))
    lines = error_split.format_split(s).split('\n')
    assert lines[0] == ('  position error by source (first order, eq. 19)   RMS [m]   share of '
                        'MSE')
    labels = ['UAV position', 'UAV attitude', 'joint angles', 'CLIK reference', 'residual',
              'total']
    assert [ln[4:50].rstrip() for ln in lines[1:7]] == labels
    assert lines[7].startswith('    (UAV position: x/y ') and len(lines) == 8


def test_request_sets_uam_debug_to_one(monkeypatch):
    from uam_core import debug

    for name in debug.SYNONYMS:
        # setenv first: then the teardown restores the variable's absence, and the
        # UAM_DEBUG that request() sets does not leak into the tests after this one
        monkeypatch.setenv(name, '')
        monkeypatch.delenv(name)
    assert not debug.requested()
    debug.request()
    assert os.environ['UAM_DEBUG'] == '1' and debug.requested()


@pytest.mark.parametrize('law,key', [('stwca', 'control.stwca.roll.lambda'),
                                     ('pid', 'control.pid.roll.kp')])
def test_inner_loop_set_params_takes_the_new_gains(load, law, key):
    from uam_core.control.quad import InnerLoop, LoopParams

    p = load(controller=law)
    p2 = dict(p, **{key: 2.0 * p[key]})
    live = InnerLoop(LoopParams.from_params(p, law, 'roll'), 'roll', 0.001)
    live.set_params(p2)
    fresh = InnerLoop(LoopParams.from_params(p2, law, 'roll'), 'roll', 0.001)
    for e, e_dot in ((0.1, -0.2), (0.05, 0.3), (-0.2, 0.0)):
        assert live(e, e_dot, 0.5) == fresh(e, e_dot, 0.5)
    assert live.diagnostics() == fresh.diagnostics()


def test_tf_tree_frames_and_rotor_transforms(load):
    from uam_core import urdf
    from uam_core.model import PhysicalParams
    from uam_core.tf_frames import TfTree

    phys = PhysicalParams.from_params(load())
    tree = TfTree(phys)
    frames = (('world', 'base_link'), ('base_link', 'link1'), ('link1', 'link2'))
    assert tree.moving_frames == frames
    got = tree.transforms((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), (0.3, -0.4))
    assert [(t.parent, t.child) for t in got] == list(frames)
    arm = phys.uav.rotor_arm_length
    rotors = [(t.parent, t.child, t.translation, t.rotation) for t in tree.static[:4]]
    assert rotors == [('base_link', f'rotor{i}', (cx * arm, cy * arm, 0.0), (0.0, 0.0, 0.0, 1.0))
                      for i, (cx, cy) in zip(range(1, 5), urdf.ROTOR_DIRECTIONS)]
    assert urdf.ROTOR_DIRECTIONS == ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


@pytest.mark.parametrize('key', ['joint1_axis', 'joint2_axis', 'link_direction'])
def test_a_zero_axis_is_refused_naming_its_key(load, key):
    import dataclasses
    from uam_core.model import PhysicalParams, UamModel
    from uam_core.tf_frames import TfTree

    phys = PhysicalParams.from_params(load())
    bad = dataclasses.replace(phys, arm=dataclasses.replace(phys.arm, **{key: (0.0, 0.0, 0.0)}))
    with pytest.raises(ValueError, match=f'^arm.{key}: axis must not be zero$'):
        TfTree(bad)
    for source in ('urdf', 'hand'):
        with pytest.raises(ValueError, match=f'^arm.{key}: axis must not be zero$'):
            UamModel(bad, source=source)


def test_reraise_shows_every_link_that_from_none_hid(monkeypatch):
    from uam_core import debug

    def fail():
        try:
            try:
                {}['uav.mass']
            except KeyError:
                raise LookupError('no mass') from None
        except LookupError:
            raise ValueError('bad configuration') from None

    monkeypatch.setenv('UAM_DEBUG', '1')
    with pytest.raises(ValueError) as info:
        try:
            fail()
        except ValueError as exc:
            debug.reraise(exc)
    middle = info.value.__context__
    assert isinstance(middle, LookupError) and not middle.__suppress_context__
    assert isinstance(middle.__context__, KeyError)


# not named test_uam_...: scripts/mutation.sh leaves those out (they run the command line)
@pytest.mark.parametrize('value,on', [('', False), ('0', False), (' 0 ', False), ('1', True),
                                      ('yes', True)])
def test_debug_variable_of_zero_or_empty_is_off(monkeypatch, value, on):
    from uam_core import debug

    monkeypatch.delenv('UAM_TRACEBACK', raising=False)
    monkeypatch.setenv('UAM_DEBUG', value)
    assert debug.requested() is on


def test_wind_is_the_mean_plus_turbulence_plus_gust_from_its_start(load):
    """Wind is the mean plus turbulence plus gust from its start.

    The wind's three parts add (none replaces another), the mean wind blows from
    scenario.wind.start itself, the turbulence is the Dryden sample of the tick, and a gust
    of any length rises as 1 - cos over that length.
    """
    from uam_core.disturbance import Disturbance

    p = dict(load(), **{'scenario.wind.speed': 4.0, 'scenario.wind.drag_coefficient': 0.05,
                        'scenario.wind.start': 1.0,
                        'scenario.dryden.intensity': (1.0, 1.0, 0.5),
                        'scenario.dryden.scale_length': (2.0, 2.0, 1.0),
                        'scenario.gust.amplitude': (0.0, 3.0, 0.0),
                        'scenario.gust.start': 2.0, 'scenario.gust.length': 4.0})
    d = Disturbance(p)
    assert np.array_equal(d.wind(0.999), np.zeros(3))
    for t, gust in ((1.0, 0.0), (1.5, 0.0), (3.0, 1.5), (4.0, 3.0), (5.0, 1.5)):
        expected = np.array([4.0, gust, 0.0]) + d.dryden.at(int(round(t / d.tc)))
        np.testing.assert_allclose(d.wind(t), expected, rtol=0, atol=1e-12)


def test_controller_set_params_is_a_controller_built_with_them(load):
    """Controller set params is a controller built with them.

    A live change gives the same commands as a controller built with the new values:
    the model terms stay on for STWCA and for PID with feed-forward.
    """
    from uam_core.control.quad import QuadController
    from uam_core.signals import References
    from uam_core.schedule import Simulation, measure

    for law, key in (('stwca', 'control.stwca.roll.lambda'), ('pid', 'control.pid.roll.kp')):
        p = dict(load(controller=law), **{'control.pid.feedforward': 'full'})
        p2 = dict(p, **{key: 1.5 * p[key]})
        sim = Simulation(p)
        for _ in range(30):
            sim.tick()
        live, fresh = QuadController(p, sim.tc), QuadController(p2, sim.tc)
        live.set_params(p2)
        ref = References(0.03, np.array([0.1, -0.1, 1.2, 0.2, 0.3, -0.2]),
                         np.array([0.2, 0.1, -0.3, 0.4, 0.0, 0.1]),
                         np.array([1.0, -2.0, 0.5, 3.0, 0.2, -0.1]), np.zeros(6))
        meas = measure(sim.plant, 0.03)
        for _ in range(3):
            np.testing.assert_array_equal(live.step(meas, ref), fresh.step(meas, ref))


def test_violations_name_every_missing_uncallable_or_over_demanding_member():
    from uam_core import contracts

    class Proto:
        rate: float

        def first(self, x):
            ...

        def second(self, y, z):
            ...

    class Empty:
        pass

    class Uncallable:
        rate = 1.0
        first = 3.0

        def second(self, y, z):
            pass

    class Extra:
        rate = 1.0

        def first(self, x, w):
            pass

        def second(self, y, z, k=0, *args, **kwargs):
            pass

    assert contracts.violations(Empty(), Proto) == [
        "Empty: no attribute 'rate'", 'Empty: no method first()', 'Empty: no method second()']
    assert contracts.violations(Uncallable(), Proto) == ['Uncallable: no method first()']
    assert contracts.violations(Extra(), Proto) == ["Extra.first: extra required parameters "
                                                    "['w']"]


@pytest.mark.parametrize('T', [0.7, 2.5])
def test_dryden_filters_are_the_documented_transfer_functions(T):
    """Dryden filters are the documented transfer functions.

    H_u = 1 / (1 + T s) and H_v = H_w = (1 + sqrt(3) T s) / (1 + T s)^2 (unit gain,
    before the scaling to the intensities), at a few frequencies.
    """
    from uam_core.disturbance import _shape

    for w in (0.3, 1.0, 4.0):
        s = 1j * w
        for kind, want in (('u', 1.0 / (1.0 + T * s)),
                           ('v', (1.0 + math.sqrt(3.0) * T * s) / (1.0 + T * s) ** 2)):
            A, B, C = _shape(kind, T)
            H = (C @ np.linalg.solve(s * np.eye(len(A)) - A, B))[0, 0]
            assert abs(H - want) < 1e-12, (kind, w)


def test_dryden_starts_from_its_stationary_state():
    """Dryden starts from its stationary state.

    Sample 0 is the output of the initial state drawn from the stationary distribution
    (not a zero row before it), and sample k is the k-th step of the recursion.
    """
    from uam_core.disturbance import Dryden

    d = Dryden((1.0, 1.0, 0.5), (2.0, 2.0, 1.0), 4.0, 0.001, 7)
    x0 = d.x.copy()
    first = d.at(0)
    assert np.any(first != 0.0)
    np.testing.assert_allclose(first, d.C @ x0, rtol=1e-12, atol=1e-15)
    assert d.samples.shape[1] == 3 and len(d.samples) >= 1


def _min_jerk(tau: float) -> tuple[float, float]:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and ds/dtau, tau clamped to [0, 1], expanded."""
    tau = min(max(tau, 0.0), 1.0)
    return (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5,
            30 * tau ** 2 - 60 * tau ** 3 + 30 * tau ** 4)


@pytest.mark.parametrize('move,hold', [(1.7, 0.6), (0.45, 0.25)])  # legs over and under 1 s
def test_pick_and_place_is_its_piecewise_minimum_jerk_definition(move, hold):
    """Pick and place is its piecewise minimum jerk definition.

    The pick-and-place at times all over its legs, against its definition written out:
    hold the start for hold_time; leg k moves from waypoint k to k + 1 in move_time with
    s(tau) of the minimum-jerk profile, then holds; after the last, stays. Waypoints are
    offsets (dx dy dz dyaw) onto x, y, z and yaw; roll and pitch never move. The rate is
    the profile's too, and the position's finite difference.
    """
    from uam_core.trajectory import PickAndPlace, PickAndPlaceParams

    wps = [(0.3, -0.2, 0.1, 0.5), (-0.1, 0.4, -0.25, -0.7), (0.05, 0.05, 0.3, 0.2)]
    pp = PickAndPlace(params=PickAndPlaceParams(tuple(x for w in wps for x in w), move, hold))
    kappa0 = np.array([0.4, -0.3, 1.2, 0.02, -0.05, 0.9])
    pp.start(kappa0)
    points = [np.zeros(6)] + [np.array([dx, dy, dz, 0.0, 0.0, dyaw]) for dx, dy, dz, dyaw in wps]
    leg = move + hold
    for t in np.linspace(0.0, hold + 3 * leg + 2.0, 997):
        k = int((t - hold) // leg) if t >= hold else -1  # the leg t is in (-1: first hold)
        if k < 0:
            want, rate = points[0], np.zeros(6)
        elif k >= len(wps):
            want, rate = points[-1], np.zeros(6)
        else:
            s, ds = _min_jerk((t - hold - k * leg) / move)
            step = points[k + 1] - points[k]
            want, rate = points[k] + s * step, ds / move * step
        pose, got = pp.sample(float(t))
        np.testing.assert_allclose(pose, kappa0 + want, rtol=0, atol=1e-12, err_msg=str(t))
        np.testing.assert_allclose(got, rate, rtol=0, atol=1e-12, err_msg=str(t))
        h = 1e-6
        fd = (pp.sample(float(t) + h)[0] - pp.sample(float(t) - h)[0]) / (2 * h)
        np.testing.assert_allclose(fd, got, rtol=0, atol=1e-5, err_msg=str(t))
    # the same from the flat parameters, and waypoint lists of no multiple of four refused
    flat = {'pick_and_place.waypoints': [x for w in wps for x in w],
            'pick_and_place.move_time': move, 'pick_and_place.hold_time': hold}
    same = PickAndPlace(flat)
    same.start(kappa0)
    assert np.array_equal(same.sample(2.0)[0], pp.sample(2.0)[0])
    for bad in ([], [0.1, 0.2, 0.3], [0.1] * 5):
        with pytest.raises(ValueError, match=rf'^pick_and_place.waypoints: {len(bad)} numbers, '
                                             'not a positive multiple of 4'):
            PickAndPlace({**flat, 'pick_and_place.waypoints': bad})


def _implicit_s(sigma: float, k1: float, k2: float, H: float) -> tuple[float, float]:
    """(s, sign) of s + H K1 |s|^(1/2) sign(s) + H^2 K2 sign(s) = sigma, by bisection.

    Inside the band |sigma| <= H^2 K2, s = 0 and the set-valued sign is sigma / (H^2 K2).
    """
    band = H * H * k2
    if abs(sigma) <= band:
        return 0.0, sigma / band
    lo, hi = 0.0, abs(sigma)  # |s| solves |s| + H K1 |s|^(1/2) = |sigma| - band
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mid + H * k1 * math.sqrt(mid) < abs(sigma) - band else (lo, mid)
    return math.copysign(0.5 * (lo + hi), sigma), math.copysign(1.0, sigma)


@pytest.mark.parametrize('horizon', [0.0005, 0.02])  # under two periods (taken as two); over
def test_implicit_stw_step_is_its_definition(horizon):
    """Implicit stw step is its definition.

    implicit_stw, period by period against its module docstring: s of the implicit
    equation over H = max(horizon, 2 h) (solved here by bisection), u_k = v_k + (s -
    sigma_k) / H, v_k+1 = v_k - h K2 sign(s); K1 += h rate (-h rate inside the band mu),
    kept in [k1_min, k1_max]; K2 = 2 epsilon K1 + beta_0 + 4 epsilon^2; reset: K1 = k1_0
    (within its bounds), v = 0.
    """
    from uam_core.control.implicit_stw import ImplicitAdaptiveSuperTwisting, ImplicitStwGains

    h = 0.001
    g = ImplicitStwGains(lam=3.0, horizon=horizon, k1_0=2.5, k1_min=2.49, k1_max=2.512,
                         rate=3.0, band=0.05, epsilon=0.7, beta_0=0.3)
    for k1 in (0.0, 1.3, 40.0):
        assert g.k2(k1) == pytest.approx(2 * 0.7 * k1 + 0.3 + 4 * 0.49, rel=1e-15)
    law = ImplicitAdaptiveSuperTwisting(g, h)
    H = max(horizon, 2 * h)
    k1, v = 2.5, 0.0
    rng = np.random.default_rng(5)
    # inside the band often enough to reach the floor, outside to reach the ceiling
    for sigma in [0.3, -0.2, 0.01, -0.04, 1e-7, 0.0, -0.003, 0.02, 0.001, -0.01,
                  *rng.normal(0, 0.3, 40)]:
        k2 = 2 * 0.7 * k1 + 0.3 + 4 * 0.49
        s, sgn = _implicit_s(float(sigma), k1, k2, H)
        want = v + (s - sigma) / H
        assert law.k1 == pytest.approx(k1, abs=1e-12) and law.v == pytest.approx(v, abs=1e-12)
        assert law(float(sigma)) == pytest.approx(want, rel=1e-9, abs=1e-9)
        v -= h * k2 * sgn
        k1 = min(max(k1 + h * 3.0 * (1.0 if abs(sigma) > 0.05 else -1.0), 2.49), 2.512)
        assert law.k2 == pytest.approx(2 * 0.7 * k1 + 0.3 + 4 * 0.49, abs=1e-12)
    assert law.v != 0.0
    law.reset()
    assert (law.k1, law.v) == (2.5, 0.0)
    assert law.k2 == pytest.approx(2 * 0.7 * 2.5 + 0.3 + 4 * 0.49, rel=1e-15)


def test_lemniscate_is_its_definition_and_its_rate_the_positions_derivative():
    """Lemniscate is its definition and its rate the positions derivative.

    The lemniscate of Gerono against its docstring, at times before, in and after the
    ramp: s = w g(t) with w = 2 pi / period and g the ramp's integral (written out here:
    T u^4 (2.5 - 3 u + u^2) in the ramp, t - T/2 after it); x = A sin s, y = B sin 2s,
    z = a_z (1 - cos s), yaw = a_psi sin s about the anchor, roll and pitch the anchor's;
    the rate is the time derivative (finite difference), and the typed parameters give the
    trajectory the flat ones give.
    """
    from uam_core.trajectory import Lemniscate, LemniscateParams

    A, B, P, T, a_psi, a_z = 0.7, 0.3, 9.0, 2.0, 0.4, 0.15
    traj = Lemniscate(params=LemniscateParams(A, B, P, T, a_psi, a_z))
    kappa0 = np.array([0.4, -0.3, 1.2, 0.02, -0.05, 0.9])
    traj.start(list(kappa0))
    w = 2 * math.pi / P
    for t in np.linspace(-0.5, T + 2 * P, 613):
        u = min(max(t / T, 0.0), 1.0)
        g = T * u ** 4 * (2.5 - 3 * u + u * u) if t < T else t - T / 2
        s = w * g
        want = kappa0 + [A * math.sin(s), B * math.sin(2 * s), a_z * (1 - math.cos(s)),
                         0.0, 0.0, a_psi * math.sin(s)]
        pose, rate = traj.sample(float(t))
        np.testing.assert_allclose(pose, want, rtol=0, atol=1e-12, err_msg=str(t))
        dt = 1e-6
        fd = (traj.sample(float(t) + dt)[0] - traj.sample(float(t) - dt)[0]) / (2 * dt)
        np.testing.assert_allclose(rate, fd, rtol=0, atol=1e-6, err_msg=str(t))
    flat = {'lemniscate.length': A, 'lemniscate.width': B, 'lemniscate.period': P,
            'lemniscate.ramp_time': T, 'lemniscate.yaw_amplitude': a_psi,
            'lemniscate.height_amplitude': a_z}
    same = Lemniscate(flat)
    same.start(kappa0)
    assert np.array_equal(same.sample(3.3)[0], traj.sample(3.3)[0])


def test_implicit_step_without_k2_at_sigma_zero_stays_put():
    """Implicit step without k2 at sigma zero stays put.

    K2 = 0 leaves no band: at sigma = 0 (and v = 0) the step asks nothing and its sign
    is 0, not a division by the empty band; off zero it is the plain sign.
    """
    from uam_core.control.super_twisting import implicit_step

    assert implicit_step(0.0, 0.0, 3.0, 0.0, 0.002) == (0.0, 0.0)
    u, sgn = implicit_step(-0.01, 0.0, 3.0, 0.0, 0.002)
    assert sgn == -1.0 and u > 0.0


def test_the_paper_plant_lags_its_rotors_in_closed_form_too(load):
    """The paper plant lags its rotors in closed form too.

    The rotor speeds of the paper plant (eqs. 1-18) follow the first-order lag of the
    motors as the multibody plant's do: w_cmd + (w0 - w_cmd) exp(-k h / tau) after k
    steps, with a time constant under a second; a state that stops being finite is named.
    """
    import dataclasses

    from uam_core.physical import PhysicalParams
    from uam_core.plant import PlantDiverged, make_plant

    phys = PhysicalParams.from_params(load())
    tm = 0.02
    phys = dataclasses.replace(phys, uav=dataclasses.replace(phys.uav, motor_time_constant=tm))
    plant = make_plant('paper', phys, period=1e-3)
    plant.reset(np.array([0, 0, 1.0, 0, 0, 0, 0, 0]))
    hover = plant.hover_wrench()
    plant.set_commands(hover, [0.0, 0.0])
    plant.spin_up()
    w0 = plant.speeds.copy()
    plant.set_commands(hover + np.array([4.0, 0.1, 0.0, 0.0]), [0.0, 0.0])
    w_cmd = plant.speeds_cmd.copy()
    assert np.any(np.abs(w_cmd - w0) > 1.0)
    for k in range(1, 6):
        plant.step()
        want = w_cmd + (w0 - w_cmd) * math.exp(-k * plant.h / tm)
        np.testing.assert_allclose(plant.speeds, want, rtol=1e-12)
    plant.x[0] = float('nan')
    with pytest.raises(PlantDiverged, match='^paper plant state is no longer finite$'):
        plant.step()


def test_an_implicit_stw_loop_takes_new_gains_live(load):
    """An implicit stw loop takes new gains live.

    QuadController.configure on implicit_stw loops: each loop's law gets the new gains
    (its K1 kept within the new bounds), as uam set does on the graph.
    """
    from uam_core.control.gains import QuadParams
    from uam_core.control.quad import QuadController

    p = load(controller='implicit_stw')
    quad = QuadController(p, 0.001)
    q = dict(p)
    for loop in ('z', 'roll'):
        q[f'control.implicit_stw.{loop}.k1_max'] = 0.5 * p[f'control.implicit_stw.{loop}.k1_max']
        q[f'control.implicit_stw.{loop}.band'] = 3.0 * p[f'control.implicit_stw.{loop}.band']
    new = QuadParams.from_params(q)
    quad.configure(new)
    for loop, lp in zip(quad.inner.values(), new.loops):
        assert loop.stw.gains == lp.stw
        assert lp.stw.k1_min <= loop.stw.k1 <= lp.stw.k1_max
        assert loop.stw.k2 == lp.stw.k2(loop.stw.k1)
    assert quad.inner['z'].stw.gains.band == 3.0 * p['control.implicit_stw.z.band']


def test_step_sine_and_wind_drag_forces_add(load):
    """Step sine and wind drag forces add.

    The force on the UAV is the step force plus the sinusoid A sin(2 pi f (t - start))
    from its start plus the wind's drag k |w| w: the three add, none replaces another, and
    the sine's phase counts from its own start.
    """
    from uam_core.disturbance import Disturbance

    A, f, t0, k = (0.4, -0.3, 0.2), 0.7, 1.3, 0.05
    p = dict(load(scenario='uav_force_x'),
             **{'scenario.sine_force.amplitude': A, 'scenario.sine_force.frequency': f,
                'scenario.sine_force.start': t0, 'scenario.wind.speed': 4.0,
                'scenario.wind.drag_coefficient': k, 'scenario.wind.start': 0.0})
    d = Disturbance(p)
    for t in (0.5, 1.3, 2.0, 4.9, 5.0, 6.25):
        w = d.wind(t)
        want = (d.step_force(t) + k * np.linalg.norm(w) * w
                + (np.array(A) * math.sin(2 * math.pi * f * (t - t0)) if t >= t0 else 0.0))
        np.testing.assert_allclose(d.sample(t), want, rtol=0, atol=1e-12, err_msg=str(t))
    assert np.any(d.step_force(6.25) != 0.0) and np.any(d.wind(6.25) != 0.0)


def test_a_plant_with_the_arm_held_carries_a_payload_with_the_arm_still_held(load):
    """A plant with the arm held carries a payload with the arm still held.

    carry() on a plant whose arm joints are held (six coordinates): the new model holds
    them too, the state keeps its size, and the vehicle slows (its momentum is shared with
    the payload; tests/test_payload_pickup.py checks the momentum itself).
    """
    from uam_core.physical import PhysicalParams
    from uam_core.plant import make_plant

    phys = PhysicalParams.from_params(load())
    plant = make_plant('multibody', phys, period=1e-3, lock_arm=True)
    plant.reset(np.array([0, 0, 1.0, 0, 0, 0, 0, 0]))
    plant.x[plant.n:plant.n + 3] = [0.3, 0.1, 0.0]
    m0, nq = plant.model.total_mass, plant.model.nq
    plant.carry(0.2)
    assert (plant.n, plant.model.nq, plant.x.shape) == (6, nq, (12,))
    assert plant.model.total_mass == pytest.approx(m0 + 0.2, rel=1e-12)
    assert 0.0 < np.linalg.norm(plant.x[6:9]) < np.linalg.norm([0.3, 0.1, 0.0])  # slowed
    plant.step()
    assert np.isfinite(plant.x).all()


def test_a_new_plant_has_no_payload_a_free_arm_and_nothing_applied(load, monkeypatch):
    """A new plant has no payload, a free arm and nothing applied.

    Plant's defaults (payload_mass 0, lock_arm False) and its keywords, which the
    multibody plant passes on; a plant built is at rest: its rotors stopped (actual and
    commanded speeds), no wrench U1..U4 and no joint torques applied, each of its size.
    """
    from uam_core import kernels
    from uam_core.model import UamModel
    from uam_core.physical import PhysicalParams
    from uam_core.plant import MultibodyPlant

    monkeypatch.setattr(kernels, 'ENABLED', False)  # the same plant, built faster
    phys = PhysicalParams.from_params(load())
    bare = UamModel(phys)
    plant = MultibodyPlant(phys, 1e-3)
    assert (plant.n, plant.lock_arm) == (8, False)
    # its state before any reset: at rest at the origin, eight coordinates and velocities
    assert plant.x.shape == (16,) and not plant.x.any()
    assert plant.q_full().shape == plant.v_full().shape == (8,)
    assert plant.model.total_mass == bare.total_mass and plant.model.payload_mass == 0.0
    for name, size in (('speeds', 4), ('speeds_cmd', 4), ('wrench', 4), ('effort', 2)):
        value = getattr(plant, name)
        assert isinstance(value, np.ndarray) and value.shape == (size,), name
        assert not value.any(), name
    held = MultibodyPlant(phys, 1e-3, payload_mass=0.2, lock_arm=True)
    assert (held.n, held.lock_arm) == (6, True)
    assert held.model.total_mass == pytest.approx(bare.total_mass + 0.2, rel=1e-12)


def test_the_turbulence_is_sampled_at_the_control_period_of_the_rates_given(load):
    """The turbulence is sampled at the control period of the rates given.

    Disturbance(p, rates=...) samples the Dryden turbulence at the given rates' control
    period Tc, as one built from parameters with those rates does, not at p's own.
    """
    from uam_core.disturbance import Disturbance
    from uam_core.mission import Rates

    p = dict(load(), **{'scenario.wind.speed': 4.0, 'scenario.wind.drag_coefficient': 0.05,
                        'scenario.dryden.intensity': [1.0, 0.8, 0.5]})
    control = 0.5 * p['rates.control']
    given = Disturbance(p, rates=Rates(p['rates.physics'], control))
    built = Disturbance(dict(p, **{'rates.control': control}))
    own = Disturbance(p)
    assert given.tc == built.tc == 1.0 / control != own.tc
    ts = [k * 0.013 for k in range(1, 60)]
    np.testing.assert_array_equal([given.wind(t) for t in ts], [built.wind(t) for t in ts])
    assert any(np.any(given.wind(t) != own.wind(t)) for t in ts)


@pytest.mark.parametrize('extra', [
    {'scenario.sine_force.frequency': 0.7},  # no amplitude
    {'scenario.sine_force.amplitude': [0.4, 0.0, 0.0]},  # no frequency
    {'scenario.wind.speed': 4.0, 'scenario.gust.amplitude': [1.0, 0.0, 0.0]},  # no drag
    {'scenario.wind.drag_coefficient': 0.05},  # no wind
])
def test_an_extra_force_with_a_zero_factor_is_off(load, extra):
    """An extra force with a zero factor is off.

    The scenario's zeros turn a disturbance off (config/scenarios: "zeros = off"; a drag
    coefficient of 0: no wind force): a sine without amplitude or without frequency, a
    wind without drag, a drag without wind leave the step force alone, and sample()
    returns it as the object held (its docstring).
    """
    from uam_core.disturbance import Disturbance

    d = Disturbance(dict(load(scenario='uav_force_x'), **extra))
    assert d.force.any()
    for t in (d.start, d.start + 1.3, d.start + 6.25):
        assert d.sample(t) is d.force


def test_the_hand_built_model_is_not_the_urdf_parsers_and_each_frame_is_named_once(load):
    """The hand-built model is not the URDF parser's, and each frame is named once.

    source='hand' writes the model joint by joint (the check tests/test_urdf.py makes
    compares two builds): its only frame besides the universe is the end effector; the
    URDF model has the robot description's frames, each name once, its end effector
    frame the description's own.
    """
    from uam_core import urdf
    from uam_core.model import UamModel
    from uam_core.physical import PhysicalParams

    phys = PhysicalParams.from_params(load())
    hand, parsed = UamModel(phys, source='hand'), UamModel(phys)
    assert [f.name for f in hand.pin.frames] == ['universe', urdf.END_EFFECTOR]
    assert hand.ee_frame == 1
    names = [f.name for f in parsed.pin.frames]
    assert len(names) > 2 and len(set(names)) == len(names)
    assert parsed.ee_frame == parsed.pin.getFrameId(urdf.END_EFFECTOR)


def test_slots_read_and_write_one_element_as_a_python_float_with_their_doc():
    """Slots read and write one element as a Python float, with their doc.

    uam_core.control.slots: a state or parameter slot is a property over self._s[i] or
    self._p[i] that reads the element as a float (or as ``kind``), writes it, and carries
    the docstring given.
    """
    from uam_core.control.slots import param_slot, state_slot

    class Block:
        a = state_slot(1, 'the state a')
        b = param_slot(2, 'the gain b')
        c = param_slot(0, 'the switch c', bool)

        def __init__(self):
            self._s, self._p = np.zeros(3), np.zeros(3)

    blk = Block()
    blk.a, blk.b, blk.c = 2.5, -0.75, True
    np.testing.assert_array_equal(blk._s, [0.0, 2.5, 0.0])
    np.testing.assert_array_equal(blk._p, [1.0, 0.0, -0.75])
    assert (blk.a, blk.b, blk.c) == (2.5, -0.75, True)
    assert type(blk.a) is float and type(blk.b) is float and type(blk.c) is bool
    assert (Block.a.__doc__, Block.b.__doc__, Block.c.__doc__) == (
        'the state a', 'the gain b', 'the switch c')


def _halve(x):
    return x / 2.0


def test_jit_compiles_with_numba_cached_with_numpys_error_model():
    """Jit compiles with numba, cached, with numpy's error model.

    uam_core.kernels.jit: a numba dispatcher (not the Python function) with cache=True
    (the compiled code cached on disk, the module docstring) and error_model='numpy'
    (IEEE arithmetic: a division by zero gives inf as numpy's, not an exception).
    """
    from numba.core.caching import FunctionCache
    from numba.core.dispatcher import Dispatcher

    from uam_core import kernels

    d = kernels.jit(_halve)
    assert isinstance(d, Dispatcher) and d.py_func is _halve
    assert d.targetoptions['error_model'] == 'numpy'
    assert isinstance(d._cache, FunctionCache)


@pytest.mark.parametrize('law', ['stwca', 'implicit_stw'])
def test_adapted_gains_are_k1_and_k2_of_each_loop(load, law):
    """Adapted gains are K1 and K2 of each loop.

    adapted_gains() of the arm's computed torque is (2, 2), the q1 and q2 loops' K1, K2;
    the quadrotor controller's is (4, 2), those of the z, roll, pitch and yaw loops.
    """
    from uam_core.control.computed_torque import ComputedTorque
    from uam_core.control.quad import QuadController

    p = load(controller=law)
    ct, quad = ComputedTorque(p, 0.001), QuadController(p, 0.001)
    want = [[lp.stw.k1, lp.stw.k2] for lp in ct.loops]
    assert ct.adapted_gains().shape == (2, 2)
    np.testing.assert_array_equal(ct.adapted_gains(), want)
    assert list(quad.inner) == ['z', 'roll', 'pitch', 'yaw']
    want = [[lp.stw.k1, lp.stw.k2] for lp in quad.inner.values()]
    assert quad.adapted_gains().shape == (4, 2)
    np.testing.assert_array_equal(quad.adapted_gains(), want)


def test_a_pid_feedforward_switched_off_live_is_off(load):
    """A PID feedforward switched off live is off.

    control.pid.feedforward full -> none through QuadController.configure (uam set): the
    inner loops stop carrying the model terms (a_ref), as a controller built with none.
    """
    from uam_core.control.gains import QuadParams
    from uam_core.control.quad import QuadController

    p = load(controller='pid', **{'control.pid.feedforward': 'full'})
    quad = QuadController(p, 0.001)
    assert quad.model_based is True
    assert all(loop.feedforward is True for loop in quad.inner.values())
    quad.configure(QuadParams.from_params(dict(p, **{'control.pid.feedforward': 'none'})))
    assert quad.model_based is False
    assert all(loop.feedforward is False for loop in quad.inner.values())


def test_clik_without_kernels_gives_the_compiled_references(load, monkeypatch):
    """CLIK without kernels gives the compiled references.

    With uam_core.kernels off (UAM_KERNELS=0) the CLIK of eq. 21 runs its readable
    Python (damped least squares with mu^2 I, 6 x 6) and gives the references the
    compiled rate gives, period after period.
    """
    from uam_core import kernels
    from uam_core.clik import Clik
    from uam_core.signals import Measurement

    p = load()
    cliks = []
    for on in (True, False):
        monkeypatch.setattr(kernels, 'ENABLED', on)
        cliks.append(Clik(p, 0.002))
    assert cliks[0]._fast is not None and cliks[1]._fast is None
    for k in range(6):
        meas = Measurement(0.002 * k, (0.1, -0.2, 1.0), (0.0,) * 3, (0.02, -0.01, 0.3),
                           (0.1, 0.05, 0.0), (0.2, -0.4), (0.0, 0.0))
        on, off = (c.step(meas) for c in cliks)
        for name in ('t', 'zeta', 'zeta_dot', 'zeta_ddot', 'kappa_d'):
            np.testing.assert_allclose(getattr(off, name), getattr(on, name),
                                       rtol=1e-12, atol=1e-12, err_msg=name)


def test_an_unknown_trajectory_is_a_value_error_naming_the_choices():
    """An unknown trajectory is a ValueError naming the choices.

    trajectory_params raises ValueError (its docstring) for a name not in KINDS, and the
    message lists every trajectory there is.
    """
    from uam_core.trajectory import KINDS, trajectory_params

    with pytest.raises(ValueError, match='spiral') as err:
        trajectory_params({'trajectory': 'spiral'})
    assert all(kind in str(err.value) for kind in KINDS)


def test_a_quaternion_at_a_pitch_of_90_degrees_decodes_to_plus_or_minus_half_pi():
    """The clamp of euler_from_quat is reached by a unit quaternion, not only by bad input.

    At a pitch of +-90 degrees, (0, +-sqrt(1/2), 0, sqrt(1/2)), 2 (w y - z x) rounds to
    +-1.0000000000000002: without the clamp at +-1 the square root of a negative number
    would raise.
    """
    from uam_core.signals import euler_from_quat

    r = math.sqrt(0.5)
    for sign in (1.0, -1.0):
        assert 2.0 * (r * (sign * r)) == sign * 1.0000000000000002  # past +-1: the clamp acts
        phi, theta, psi = euler_from_quat(0.0, sign * r, 0.0, r)
        # (roll and yaw are not unique at gimbal lock: finite is all that holds)
        assert theta == sign * math.pi / 2 and math.isfinite(phi) and math.isfinite(psi)
