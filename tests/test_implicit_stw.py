"""Tests of the implicit adaptive super-twisting law (issue 11 item 5).

The implicit adaptive super-twisting law (issue 11 item 5): the loop alone, and its
claims against the paper's STWCA and the PID baseline on 10 s batch runs of every
trajectory and scenario (targets of issue 11; figures in docs/implicit-stw.md).
"""

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from uam_core import params
from uam_core.control.implicit_stw import ImplicitAdaptiveSuperTwisting, ImplicitStwGains
from uam_core.control.super_twisting import implicit_step

from conftest import CONFIG

H = 1e-3  # [s]


def _gains(**kw):
    g = dict(lam=10.0, horizon=0.01, k1_0=2.0, k1_min=1.0, k1_max=50.0, rate=20.0,
             band=0.01, epsilon=2.0, beta_0=1.0)
    g.update(kw)
    return ImplicitStwGains(**g)


def _integrate(stw, d, sigma0, seconds):
    """sigma_dot = u + d (the nominal sliding dynamics and a perturbation), held per period."""
    sigma, us, sigmas = sigma0, [], []
    for _ in range(int(round(seconds / H))):
        u = stw(sigma)
        sigma += H * (u + d)
        us.append(u)
        sigmas.append(sigma)
    return np.array(us), np.array(sigmas)


@pytest.mark.parametrize('horizon', [2 * H, 0.01, 0.1])
def test_a_constant_perturbation_is_rejected_to_zero_without_chattering(horizon):
    stw = ImplicitAdaptiveSuperTwisting(_gains(horizon=horizon), H)
    us, sigmas = _integrate(stw, 3.0, 0.2, 10.0 if horizon < 0.1 else 20.0)
    assert abs(sigmas[-1]) < 1e-9 and stw.v == pytest.approx(-3.0, abs=1e-6)
    tail = us[-1000:]
    assert np.abs(np.diff(tail)).max() < 1e-9  # at rest: no numerical chattering
    # the whole transient: the variation of u is that of reaching -3 with a bounded
    # overshoot, not of a switching law (the explicit form's |du| ~ 2 h K2 every period)
    assert np.abs(np.diff(us)).sum() < 4.0 * (3.0 + abs(us[0]))


def test_the_paper_form_of_the_implicit_step_leaves_h_d():
    """With v_k in the implicit equation, sigma settles at h d, not 0.

    The reason for taking v_k out of the implicit equation: with it in (the form of
    the paper's ``discretisation: implicit``), sigma settles at h d, not 0.
    """
    sigma, v, k1, k2, d = 0.0, 0.0, 2.0, 20.0, 3.0
    for _ in range(20000):
        u, sgn = implicit_step(sigma, v, k1, k2, H)
        v -= H * k2 * sgn
        sigma += H * (u + d)
    assert sigma == pytest.approx(H * d, rel=1e-6)


def test_a_horizon_of_one_period_is_taken_as_two():
    """At H = h the band's linear law only oscillates (poles on the unit circle)."""
    one, two = (ImplicitAdaptiveSuperTwisting(_gains(horizon=x), H) for x in (H, 2 * H))
    a, _ = _integrate(one, 3.0, 0.2, 2.0)
    b, _ = _integrate(two, 3.0, 0.2, 2.0)
    assert np.array_equal(a, b) and abs(a[-1] + 3.0) < 1e-6


def test_the_gain_adapts_within_its_floor_and_ceiling():
    g = _gains(k1_0=5.0, k1_min=1.0, k1_max=6.0, rate=100.0, band=0.01)
    stw = ImplicitAdaptiveSuperTwisting(g, H)
    assert stw.k1 == 5.0 and stw.k2 == g.k2(5.0) == 2 * 2.0 * 5.0 + 1.0 + 16.0
    stw(0.5)  # outside the band: up by rate h
    assert stw.k1 == pytest.approx(5.1)
    for _ in range(50):
        stw(0.5)
    assert stw.k1 == 6.0  # the ceiling
    stw.v = 0.0
    for _ in range(200):
        stw(0.0)
    assert stw.k1 == 1.0 and stw.k2 == g.k2(1.0)  # inside the band: down to the floor
    stw.reset()
    assert (stw.k1, stw.v) == (5.0, 0.0)
    stw.set_gains(_gains(k1_min=5.5, k1_max=6.0))
    assert stw.k1 == 5.5  # the adapted gain kept within the new bounds


# ---------------------------------------------------------------------------------------
# The claims on 10 s batch runs (1 kHz): position below PID's, rotation at or below the
# paper's STWCA, each input's total variation at most twice PID's.

TRAJECTORIES = ('helix', 'lemniscate', 'pick_and_place')
SCENARIOS = ('nominal', 'uav_force_x', 'tip_mass')
LAWS = ('implicit_stw', 'stwca', 'pid')
# Where the variation target is missed on these 10 s runs, and by how much (each input's
# total variation over PID's; docs/implicit-stw.md, measured 2026-12-17 with the gains of
# config/controllers/implicit_stw.yaml): the joint torques, on the two trajectories the
# gains were not tuned on. Listed with their figures so that the documentation cannot go
# stale: a miss that goes away, a new one, or a ratio that moves fails the test.
MISSES = {('lemniscate', 'tip_mass'): {'tau2': 4.421},
          ('pick_and_place', 'nominal'): {'tau1': 2.207, 'tau2': 3.335},
          ('pick_and_place', 'tip_mass'): {'tau1': 3.283, 'tau2': 8.812}}
# Every case's figures on the same runs: implicit_stw's position RMSE [m], its largest
# variation ratio to PID's and which input that is, as docs/implicit-stw.md lists them.
FIGURES = {('helix', 'nominal'): (0.02690, 1.668, 'U3'),
           ('helix', 'uav_force_x'): (0.02932, 1.574, 'U1'),
           ('helix', 'tip_mass'): (0.02731, 1.653, 'tau2'),
           ('lemniscate', 'nominal'): (0.03899, 1.848, 'tau2'),
           ('lemniscate', 'uav_force_x'): (0.04602, 1.783, 'tau1'),
           ('lemniscate', 'tip_mass'): (0.03996, 4.421, 'tau2'),
           ('pick_and_place', 'nominal'): (0.02681, 3.335, 'tau2'),
           ('pick_and_place', 'uav_force_x'): (0.02948, 1.830, 'tau2'),
           ('pick_and_place', 'tip_mass'): (0.02913, 8.812, 'tau2')}


def _run(job):
    from uam_core.schedule import Simulation
    traj, scen, law = job
    p = params.load(params.config_files(CONFIG, scen, law, traj))
    return job, Simulation(p).run(10.0)


@pytest.fixture(scope='module')
def runs():
    jobs = [(t, s, c) for t in TRAJECTORIES for s in SCENARIOS for c in LAWS]
    with ProcessPoolExecutor(2) as ex:
        return dict(ex.map(_run, jobs))


@pytest.mark.parametrize('traj', TRAJECTORIES)
@pytest.mark.parametrize('scen', SCENARIOS)
def test_position_below_pid_and_rotation_at_or_below_stwca(runs, traj, scen):
    ours, stwca, pid = (runs[(traj, scen, c)] for c in LAWS)
    assert ours['pos_rmse'] < pid['pos_rmse']
    assert ours['rot_rmse'] <= stwca['rot_rmse']
    assert ours['pos_rmse'] == pytest.approx(FIGURES[traj, scen][0], rel=1e-3)


@pytest.mark.parametrize('traj', TRAJECTORIES)
@pytest.mark.parametrize('scen', SCENARIOS)
def test_input_variation_at_most_twice_pid(runs, traj, scen):
    ours, pid = runs[(traj, scen, 'implicit_stw')], runs[(traj, scen, 'pid')]
    ratio = {n: v / pid['variation'][n] for n, v in ours['variation'].items()}
    over = {n: r for n, r in ratio.items() if r > 2.0}
    missed = MISSES.get((traj, scen), {})
    assert set(over) == set(missed)
    for n, r in missed.items():
        assert over[n] == pytest.approx(r, abs=1e-3), n
    top = max(ratio, key=ratio.get)
    _, largest, which = FIGURES[traj, scen]
    assert top == which and ratio[top] == pytest.approx(largest, abs=1e-3)
