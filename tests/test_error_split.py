"""The first-order split of the end-effector position error (uam_core.error_split)."""

import math

import numpy as np
import pytest

from uam_core import error_split
from uam_core.kinematics import Kinematics
from uam_core.model import PhysicalParams, UamModel
from uam_core.schedule import Simulation


@pytest.fixture
def kin(load):
    return Kinematics(UamModel(PhysicalParams.from_params(load())))


def _configs(rng, n):
    q = rng.uniform(-0.6, 0.6, (n, 8))
    q[:, 0:3] += (0.3, -0.2, 1.0)
    return q


def test_each_part_is_the_finite_difference_of_its_coordinates(kin):
    """J dq of each group equals the central difference of p along that group's dq alone.

    J dq of each group equals the central difference of p along that group's dq alone:
    the Jacobian columns are matched to the right coordinates (x y z | psi theta phi | q).
    """
    rng = np.random.default_rng(3)
    q = _configs(rng, 6)
    step = rng.normal(size=(6, 8))
    h = 1e-6
    parts = error_split.split_position_error(kin, q, q + h * step, np.zeros((6, 3)))
    groups = {'uav_position': range(0, 3), 'uav_attitude': range(3, 6), 'joints': range(6, 8)}
    for name, cols in groups.items():
        for i in range(len(q)):
            d = np.zeros(8)
            d[list(cols)] = step[i, list(cols)]
            fd = (kin.ee_pose(q[i] + h * d)[0] - kin.ee_pose(q[i] - h * d)[0]) / 2.0
            np.testing.assert_allclose(parts[name][i], fd, rtol=1e-6, atol=1e-13,
                                       err_msg=f'{name}, sample {i}')
    # the UAV position enters p linearly: its part is the position difference itself
    np.testing.assert_allclose(parts['uav_position'], h * step[:, 0:3], rtol=0, atol=1e-15)


def test_parts_add_up_to_the_error_and_the_residual_is_second_order(kin):
    rng = np.random.default_rng(4)
    q = _configs(rng, 8)
    direction = rng.normal(size=(8, 8))
    p_des = rng.normal(scale=0.1, size=(8, 3)) + np.array([kin.ee_pose(x)[0] for x in q])
    residuals = []
    for h in (1e-2, 1e-3):
        q_ref = q + h * direction
        parts = error_split.split_position_error(kin, q, q_ref, p_des)
        total = p_des - np.array([kin.ee_pose(x)[0] for x in q])
        np.testing.assert_allclose(parts['total'], total, atol=1e-15)
        np.testing.assert_allclose(
            parts['reference'], p_des - np.array([kin.ee_pose(x)[0] for x in q_ref]), atol=1e-15)
        np.testing.assert_allclose(sum(parts[k] for k in (*error_split.PARTS, 'residual')), total,
                                   atol=1e-15)
        residuals.append(np.abs(parts['residual']).max())
    # ten times closer: a hundred times smaller residual (second order), not ten
    assert 50.0 < residuals[0] / residuals[1] < 200.0


def test_angles_are_wrapped(kin):
    """A yaw reference a full turn away is no error."""
    q = _configs(np.random.default_rng(5), 1)
    q_ref = q.copy()
    q_ref[0, 3] += 2.0 * math.pi
    parts = error_split.split_position_error(kin, q, q_ref, kin.ee_pose(q[0])[0][None, :])
    assert np.abs(parts['uav_attitude']).max() < 1e-12


def test_reference_configuration_takes_the_measured_roll_and_pitch():
    q = np.arange(8.0)[None, :]
    zeta_r = 10.0 + np.arange(6.0)[None, :]
    np.testing.assert_array_equal(error_split.reference_configuration(q, zeta_r),
                                  [[10.0, 11.0, 12.0, 13.0, 4.0, 5.0, 14.0, 15.0]])
    with pytest.raises(ValueError, match='zeta_r'):
        error_split.reference_configuration(q, zeta_r[:, :5])


def test_summary_shares_add_up_to_one():
    rng = np.random.default_rng(6)
    parts = {k: rng.normal(size=(50, 3)) for k in (*error_split.PARTS, 'residual')}
    parts['total'] = sum(parts.values())
    s = error_split.summarise(parts)
    assert math.isclose(sum(s['share'][k] for k in (*error_split.PARTS, 'residual')), 1.0,
                        rel_tol=1e-12)
    assert math.isclose(s['share']['total'], 1.0, rel_tol=1e-12)
    e = parts['total']
    assert math.isclose(s['rms']['total'], math.sqrt(np.mean(np.sum(e * e, axis=1))))
    assert math.isclose(s['relative_residual'], s['rms']['residual'] / s['rms']['total'])
    assert 'relative residual' in error_split.format_split(s)


def test_nominal_run_parts_add_up_within_five_percent(load):
    """Acceptance of issue 11: relative residual under 5% on the nominal run (5 s here)."""
    for controller in ('stwca', 'pid'):
        p = load(controller=controller)
        sim = Simulation(p)
        sim.run(5.0)
        a = sim.trace.arrays()
        reference = error_split.reference_configuration(a['q'], a['zeta_r'])
        parts = error_split.split_position_error(sim.kin, a['q'], reference, a['kappa_d'][:, :3])
        e = a['kappa_d'][:, :3] - a['ee_pos']
        np.testing.assert_allclose(parts['total'], e, atol=1e-12)
        s = error_split.summarise(parts)
        assert s['relative_residual'] < 0.05, (controller, s)
        assert s['rms']['total'] > 1e-3  # a real error to split, not a trivial one


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A 1 s PID batch run recorded to MCAP (the same bytes the nodes publish)."""
    from uam_core import params
    from uam_tools.batch_bag import record_batch
    from conftest import CONFIG
    p = params.load(params.config_files(CONFIG, 'nominal', 'pid'))
    sim = Simulation(p)
    path = tmp_path_factory.mktemp('split') / 'run.mcap'
    rec = record_batch(sim, path)
    sim.run(1.0)
    rec.close()
    return sim, path


def test_a_bag_gives_the_split_of_the_run_it_recorded(recorded, monkeypatch):
    """The split of `uam analyze` from the bag's state topics equals the run's.

    uam analyze's split: q and zeta_r read back from the bag's state topics equal the
    run's (in bulk and message by message), and so does the split.
    """
    from uam_tools import analysis
    sim, path = recorded
    a = sim.trace.arrays()
    run = analysis.read_run(path)
    np.testing.assert_allclose(run.extra['q'], a['q'], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.extra['zeta_r'], a['zeta_r'], rtol=0, atol=1e-12)
    m = analysis.metrics_of(path)
    reference = error_split.reference_configuration(a['q'], a['zeta_r'])
    direct = error_split.summarise(error_split.split_position_error(
        sim.kin, a['q'], reference, a['kappa_d'][:, :3]))
    for part in (*error_split.PARTS, 'total'):
        assert math.isclose(m['error_split']['rms'][part], direct['rms'][part], rel_tol=1e-6,
                            abs_tol=1e-12), part
    assert 'position error by source' in analysis.format_analysis(m)
    monkeypatch.setattr(analysis, '_bulk', lambda datas, raw: None)
    slow = analysis.read_run(path)
    np.testing.assert_array_equal(slow.extra['zeta_r'], run.extra['zeta_r'])
    np.testing.assert_allclose(slow.extra['q'], run.extra['q'], rtol=0, atol=1e-15)
    assert analysis.read_run(path, state=False).extra.get('q') is None
    assert analysis.error_split_of(analysis.read_run(path, state=False)) is None


def test_bulk_reading_refuses_what_it_cannot_read_safely():
    from uam_tools import analysis
    from uam_runtime import cdr
    raw = analysis._RAW['/uam/joint_states']
    template = cdr.joint_state(['q1', 'q2'], position=2, velocity=2, effort=2)
    msgs = [template.encode(k * 1_000_000, (0.1 * k, -0.2 * k), (0.3, 0.4), (0.0, 0.0))
            for k in range(1, 8)]
    stamps, values = analysis._bulk(msgs, raw)
    np.testing.assert_array_equal(stamps, [k * 1_000_000 for k in range(1, 8)])
    np.testing.assert_allclose(values, [[0.1 * k, -0.2 * k] for k in range(1, 8)])
    assert analysis._bulk(msgs[:1], raw) is None  # too few to find the layout
    assert analysis._bulk(msgs + [msgs[0] + b'\0\0\0\0'], raw) is None  # lengths differ


def test_the_figure_is_drawn_from_runs_with_a_split(recorded, tmp_path):
    from uam_tools import analysis, plots
    _, path = recorded
    run = analysis.read_run(path)
    assert plots.error_split_figure([run], tmp_path / 'none.png') is None  # not computed yet
    run.extra['error_split'] = analysis.error_split_of(run)
    out = plots.error_split_figure([run], tmp_path / 'split.png')
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    files = plots.paper_figures([analysis.read_run(path)], tmp_path / 'all')
    assert tmp_path / 'all' / 'error_split.png' in files
