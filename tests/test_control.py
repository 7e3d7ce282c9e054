"""Control laws on their own: super-twisting, the adaptation options, CLIK."""

import math

import numpy as np
import pytest

from uam_core.clik import Clik
from uam_core.control.super_twisting import AdaptiveSuperTwisting, StwGains
from uam_core.schedule import build_plant, measure


def _run_stw(stw, h, d, sigma0=1.0, seconds=5.0):
    """sigma_dot = u + d(t), integrated finely between control samples (ZOH on u)."""
    sigma, out = sigma0, []
    n = 20
    for k in range(int(seconds / h)):
        u = stw(sigma)
        for j in range(n):
            t = (k + j / n) * h
            sigma += (h / n) * (u + d(t))
        out.append(sigma)
    return np.array(out)


@pytest.mark.parametrize('discretisation', ['explicit', 'implicit'])
def test_super_twisting_drives_sigma_to_a_band_despite_unknown_bounded_d(discretisation):
    h = 1e-3
    stw = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 50.0, 0.01, 0.01), h,
                                discretisation=discretisation)
    d = lambda t: 0.8 * math.sin(2.0 * t) + 0.3  # noqa: E731 - unknown to the controller
    sig = _run_stw(stw, h, d)
    tail = np.abs(sig[-2000:])
    assert tail.max() < 0.05  # reached and kept a band around zero
    # it did so by adapting: the initial gains 0.1 alone do not reject |d| up to 1.1
    assert stw.k2 > 1.1
    fixed = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 0.0, 0.01, 0.01), h, 0.1, 0.1,
                                  discretisation=discretisation)
    assert np.abs(_run_stw(fixed, h, d)[-2000:]).max() > 0.5


def test_fixed_gain_super_twisting_converges_in_finite_time_to_order_h2():
    h = 1e-3
    # floor = ceiling pins K1 = K2 = 3: the classic fixed-gain super-twisting
    stw = AdaptiveSuperTwisting(StwGains(1.0, 3.0, 3.0, 0.0, 1e3, 0.01), h, 3.0, 3.0)
    sig = _run_stw(stw, h, lambda t: 0.5 * math.sin(t), seconds=4.0)
    assert np.abs(sig[-1000:]).max() < 50 * h * h


def test_gain_floor_and_ceiling_bound_the_adaptation():
    h = 1e-3
    stw = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 500.0, 0.01, 0.01), h,
                                gain_floor=0.05, gain_ceiling=2.0)
    _run_stw(stw, h, lambda t: 3.0 * math.copysign(1.0, math.sin(5 * t)), seconds=2.0)
    assert 0.05 <= stw.k1 <= 2.0 and 0.05 <= stw.k2 <= 2.0
    free = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 500.0, 0.01, 0.01), h)
    _run_stw(free, h, lambda t: 3.0 * math.copysign(1.0, math.sin(5 * t)), seconds=2.0)
    assert max(free.k1, free.k2) > 2.0  # without the ceiling it does go higher
    # Inside the band the gains decay (K_dot = -K): the floor stops them, without it they
    # go on towards zero.
    for floor, check in ((0.05, lambda k: k == 0.05), (0.0, lambda k: k < 0.01)):
        quiet = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 500.0, 0.01, 0.01), h,
                                      gain_floor=floor)
        _run_stw(quiet, h, lambda t: 0.0, sigma0=0.0, seconds=5.0)
        assert check(quiet.k1) and check(quiet.k2), (floor, quiet.k1, quiet.k2)


def test_gains_decay_inside_the_band_as_written():
    """Eqs. 38-39: K_dot = -K while |sigma| <= epsilon."""
    h = 1e-3
    stw = AdaptiveSuperTwisting(StwGains(1.0, 1.0, 1.0, 10.0, 0.1, 0.01), h)
    for _ in range(1000):
        stw(0.0)
    assert stw.k1 == pytest.approx((1 - h) ** 1000) and stw.k2 == pytest.approx((1 - h) ** 1000)


def test_implicit_super_twisting_has_no_numerical_chattering():
    """At a large gain the explicit form chatters at O(h K1)^2; the implicit one settles."""
    h = 2e-3
    tails = {}
    for disc in ('explicit', 'implicit'):
        stw = AdaptiveSuperTwisting(StwGains(1.0, 200.0, 200.0, 0.0, 1e3, 0.01), h,
                                    discretisation=disc)
        tails[disc] = np.abs(_run_stw(stw, h, lambda t: 0.0, seconds=1.0)[-200:]).max()
    assert tails['implicit'] < 1e-9 < tails['explicit']


def test_clik_converges_to_a_fixed_desired_pose(load):
    p = load(**{'helix.radius': 0.0, 'helix.climb_rate': 0.0, 'helix.roll_amplitude': 0.0,
                'helix.pitch_amplitude': 0.0, 'helix.yaw_amplitude': 0.0})
    tc = 1.0 / p['rates.control']
    clik = Clik(p, tc)
    plant = build_plant(p)
    meas = measure(plant, 0.0)
    clik.reset(meas)
    # Desired pose away from the start: CLIK's zeta_r must bring kappa_r onto it.
    target = clik.trajectory.origin + np.array([0.3, -0.2, 0.1, 0.2, -0.15, 0.3])
    clik.trajectory.start(target)
    for k in range(1000):
        ref = clik.step(measure(plant, k * tc))
    assert np.abs(clik.error).max() < 1e-6
    assert np.abs(ref.zeta_dot).max() < 1e-4


@pytest.mark.parametrize('tau', [0.0, 0.005, 0.02])
def test_filtered_derivative_returns_a_ramps_slope(tau):
    """A lag filter on a ramp 2 t gives 2 (1 - exp(-t / tau)), the slope after a lag tau.

    s / (tau s + 1) on a ramp 2 t: 2 (1 - exp(-t / tau)), the slope after a lag tau.
    """
    from uam_core.control.filters import FilteredDerivative
    h = 1e-3
    d = FilteredDerivative(tau, h)
    y = [d(2.0 * k * h) for k in range(2000)]
    assert y[0] == 0.0 and y[-1] == pytest.approx(2.0, rel=1e-12)
    for k in (1, 3, 5, 20, 100):
        expected = 2.0 if tau == 0.0 else 2.0 * (1.0 - math.exp(-k * h / tau))
        assert y[k] == pytest.approx(expected, rel=1e-9), k


def test_K1_adapts_on_sigma_dot_not_on_sigma():
    """K1 adapts on |sigma_dot| (eqs. 38, 40), K2 on |sigma| only (eq. 39).

    Eq. 38 with psi = |sigma_dot| (eq. 40): two sigma histories with the same |sigma|
    at every tick, one still and one flipping sign each tick, give the same K2 (eq. 39
    reads |sigma| only) and very different K1.
    """
    h = 1e-3
    still = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 50.0, 0.01, 0.01), h)
    flip = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 50.0, 0.01, 0.01), h)
    for k in range(200):
        still(0.5)
        flip(0.5 if k % 2 == 0 else -0.5)
    assert still.k2 == pytest.approx(flip.k2, rel=1e-12) and still.k2 > 1.0
    # still: sigma_dot = 0, K1 grows by h alpha / epsilon a tick; flip: |sigma_dot| > 40
    assert still.k1 == pytest.approx(0.1 + 199 * h * 50.0 / 0.01 + h * 50.0 / 0.01, rel=1e-9)
    # (the first tick has sigma_dot = 0 for both: 5.0 of flip's K1 comes from it)
    assert flip.k1 < 0.1 + h * 50.0 / 0.01 + 200 * h * 50.0 / 40.0
    assert still.k1 > 100.0 * flip.k1
