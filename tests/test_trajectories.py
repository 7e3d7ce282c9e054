"""Tests of the desired trajectories (issue 11 item 4).

The desired trajectories (issue 11 item 4): smooth from hover, waypoints reached, chosen
by the YAML (``trajectory`` and config/trajectories/), refused with one line when wrong.
"""

import subprocess
import sys

import numpy as np
import pytest

from uam_core import params
from uam_core.trajectory import Helix, Lemniscate, PickAndPlace, make_trajectory, minimum_jerk

from conftest import CONFIG, ROOT

KINDS = ('helix', 'lemniscate', 'pick_and_place')
KAPPA0 = np.array([0.1, -0.2, 0.5, 0.05, -0.03, 0.4])  # an anchor pose [m, rad]
DT = 1e-4  # [s] finite-difference step


def _traj(kind):
    p = params.load(params.config_files(CONFIG, 'nominal', 'pid', kind))
    traj = make_trajectory(p)
    traj.start(KAPPA0)
    return traj, p


def _series(traj, times):
    pose, rate = zip(*(traj.sample(float(t)) for t in times))
    return np.array(pose), np.array(rate)


@pytest.mark.parametrize('kind', KINDS)
def test_the_yaml_selects_the_trajectory(kind):
    traj, p = _traj(kind)
    assert p['trajectory'] == kind
    assert type(traj) is {'helix': Helix, 'lemniscate': Lemniscate,
                          'pick_and_place': PickAndPlace}[kind]


@pytest.mark.parametrize('kind', KINDS)
def test_smooth_from_hover(kind):
    """Each trajectory starts at rest at the anchor and is smooth in pose, rate, acceleration.

    At rest at the anchor at t = 0 with zero acceleration; the rate is the derivative of
    the pose, and the acceleration (the derivative of the rate) is continuous.
    """
    traj, _ = _traj(kind)
    pose0, rate0 = traj.sample(0.0)
    assert pose0 == pytest.approx(KAPPA0, abs=1e-15) and np.array_equal(rate0, np.zeros(6))
    _, rate_dt = traj.sample(DT)
    assert np.abs(rate_dt).max() < 1e-5  # zero acceleration at t = 0: rate O(t^2)
    times = np.arange(DT, 30.0, 0.01)
    plus, _ = _series(traj, times + DT)
    minus, _ = _series(traj, times - DT)
    pose, rate = _series(traj, times)
    assert np.abs((plus - minus) / (2 * DT) - rate).max() < 1e-5  # rate = d pose / dt
    # acceleration by central differences of the rate, on a fine grid through every
    # phase (ramp end, move starts and ends, holds): no jump larger than jerk x step
    fine = np.arange(DT, 30.0, 2e-3)
    _, rp = _series(traj, fine + DT)
    _, rm = _series(traj, fine - DT)
    acc = (rp - rm) / (2 * DT)
    assert np.isfinite(acc).all() and np.abs(acc).max() > 1e-3  # it moves
    assert np.abs(np.diff(acc, axis=0)).max() < 0.05 * np.abs(acc).max()


def test_minimum_jerk_profile():
    for u, m, dm in ((0.0, 0.0, 0.0), (0.5, 0.5, 1.875), (1.0, 1.0, 0.0), (-1.0, 0.0, 0.0),
                     (2.0, 1.0, 0.0)):
        assert minimum_jerk(u) == pytest.approx((m, dm), abs=1e-15)


def test_pick_and_place_reaches_and_holds_each_waypoint():
    traj, p = _traj('pick_and_place')
    hold, move = p['pick_and_place.hold_time'], p['pick_and_place.move_time']
    wps = np.reshape(p['pick_and_place.waypoints'], (-1, 4))
    assert len(wps) >= 2 and hold > 0.0
    for i, (dx, dy, dz, dyaw) in enumerate(wps):
        want = KAPPA0 + np.array([dx, dy, dz, 0.0, 0.0, dyaw])
        arrive = hold + (i + 1) * move + i * hold  # end of move i + 1
        for t in (arrive, arrive + 0.5 * hold, arrive + hold - 1e-9):
            pose, rate = traj.sample(t)
            assert pose == pytest.approx(want, abs=1e-12) and np.abs(rate).max() < 1e-9
        mid = arrive - 0.5 * move  # halfway through the move, halfway there
        before = KAPPA0 + (np.r_[wps[i - 1][:3], 0.0, 0.0, wps[i - 1][3]] if i else 0.0)
        assert traj.sample(mid)[0] == pytest.approx(0.5 * (before + want), abs=1e-12)
    assert traj.sample(1e3)[0] == pytest.approx(want, abs=1e-12)  # stays at the last


def test_lemniscate_figure_eight_and_yaw():
    traj, p = _traj('lemniscate')
    A, B = p['lemniscate.length'], p['lemniscate.width']
    T, ramp = p['lemniscate.period'], p['lemniscate.ramp_time']
    times = np.arange(ramp, ramp + 2 * T, 1e-3)
    pose, _ = _series(traj, times)
    dx, dy = pose[:, 0] - KAPPA0[0], pose[:, 1] - KAPPA0[1]
    assert dx.max() == pytest.approx(A, rel=1e-4) and dx.min() == pytest.approx(-A, rel=1e-4)
    assert dy.max() == pytest.approx(B, rel=1e-4) and dy.min() == pytest.approx(-B, rel=1e-4)
    # the figure eight's crossing: back at the anchor's x, y every half turn
    assert np.sum(np.hypot(dx, dy) < 1e-3 * A) > 0
    yaw = pose[:, 5] - KAPPA0[5]
    assert yaw.max() == pytest.approx(p['lemniscate.yaw_amplitude'], rel=1e-4)
    assert np.array_equal(pose[:, 3:5], np.tile(KAPPA0[3:5], (len(pose), 1)))


def test_only_the_selected_trajectory_group_is_required(tmp_path):
    f = tmp_path / 'bad.yaml'
    f.write_text('/**:\n  ros__parameters:\n    trajectory: lemniscate\n')
    files = params.config_files(CONFIG, 'nominal', 'pid')
    with pytest.raises(params.ParamError, match='missing key lemniscate.length'):
        params.load([*files, f])
    p = params.load(params.config_files(CONFIG, 'nominal', 'pid', 'lemniscate'))
    assert 'helix.radius' not in p and 'pick_and_place.waypoints' not in p


@pytest.mark.parametrize('text,message', [
    ('    trajectory: spiral\n', "trajectory: 'spiral' is not one of helix, lemniscate, "
                                 'pick_and_place'),
    ('    pick_and_place: {waypoints: [0.1, 0.2, 0.3]}\n',
     'pick_and_place.waypoints: 3 numbers, not a positive multiple of 4'),
    ('    lemniscate: {period: 0.0}\n', 'lemniscate.period: value 0.0 must be > 0'),
])
def test_bad_trajectory_values_are_one_line(tmp_path, text, message):
    f = tmp_path / 'bad.yaml'
    f.write_text('/**:\n  ros__parameters:\n' + text)
    kind = 'pick_and_place' if 'pick' in text else 'lemniscate'
    files = params.config_files(CONFIG, 'nominal', 'pid', kind)
    with pytest.raises(params.ParamError) as err:
        params.load([*files, f])
    assert message in str(err.value) and str(f) in str(err.value)
    assert '\n' not in str(err.value)


def test_uam_batch_trajectory_option(tmp_path):
    def uam(*args):
        return subprocess.run([sys.executable, '-m', 'uam_tools.cli', 'batch', *args],
                              capture_output=True, text=True, cwd=ROOT, timeout=300)
    bad = uam('--trajectory', 'spiral', '--duration', '0.1')
    assert bad.returncode == 2 and 'Traceback' not in bad.stderr
    assert 'no such trajectory "spiral"' in bad.stderr
    assert 'helix, lemniscate, pick_and_place' in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    ok = uam('--trajectory', 'lemniscate', '--duration', '0.5', '--json',
             '--out', str(tmp_path / 'l.csv'))
    assert ok.returncode == 0, ok.stderr


def test_graph_equals_batch_on_a_new_trajectory(tmp_path, domain):
    """The node graph flies batch mode's lemniscate with implicit_stw, bit for bit to 1e-9.

    `uam run --trajectory lemniscate --controller implicit_stw`: the node graph (the CLIK
    node reading the same YAML) flies batch mode's trajectory, bit for bit to 1e-9.
    """
    import os

    from uam_core.schedule import Simulation
    from uam_tools import graph

    trace = tmp_path / 'trace.npz'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    r = subprocess.run([sys.executable, '-m', 'uam_tools.run_commands', '--trajectory',
                        'lemniscate', '--controller', 'implicit_stw', '--duration', '4.0',
                        '--json', '--trace', str(trace), '--no-progress', '--no-record',
                        '--out', str(tmp_path / 'run.csv')],
                       env=env, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    tr = graph.load_trace(trace)
    p = params.load(params.config_files(CONFIG, 'nominal', 'implicit_stw', 'lemniscate'))
    sim = Simulation(p)
    sim.run(4.0)
    a = sim.trace.arrays()
    assert tr['q'].shape == a['q'].shape == (4000, 8)
    assert np.abs(a['q'][-1, :2] - a['q'][0, :2]).max() > 0.05  # it flew the figure eight
    for key in ('q', 'v', 'wrench', 'effort'):
        assert np.abs(tr[key] - a[key]).max() <= 1e-9, key


def test_ramped_phase_starts_at_rest_and_no_ramp_is_full_speed_from_t_0():
    """ramped_phase: r = 0 before t = 0 and at t = 0 of a ramp; ramp_time 0 is r = 1 from t = 0."""
    from uam_core.trajectory import ramped_phase
    assert ramped_phase(-0.1, 3.0) == (0.0, 0.0) and ramped_phase(0.0, 3.0) == (0.0, 0.0)
    assert ramped_phase(-0.1, 0.0) == (0.0, 0.0)
    assert ramped_phase(0.0, 0.0) == (0.0, 1.0) and ramped_phase(2.0, 0.0) == (2.0, 1.0)
    assert ramped_phase(4.0, 3.0) == (2.5, 1.0)  # g = t - T/2 once ramped up
