"""Tests of the switches of issue 11's candidate causes and of the configured readings.

The switches of issue 11's candidate causes (docs/stwca-analysis.md): what each does, and
the configured readings, pinned so that a silent change of one fails here.
"""

import math

import numpy as np
import pytest

from uam_core.clik import Clik
from uam_core.control.filters import LowPass
from uam_core.control.quad import QuadController, model_mass
from uam_core.schedule import Simulation
from uam_core.signals import Measurement, References

RNG = np.random.default_rng(1111)
H = 1e-3


def _meas(t):
    return Measurement(t, tuple(RNG.uniform(-0.2, 0.2, 3) + (0.0, 0.0, 1.0)),
                       tuple(RNG.uniform(-0.3, 0.3, 3)), tuple(RNG.uniform(-0.2, 0.2, 3)),
                       tuple(RNG.uniform(-0.6, 0.6, 3)), tuple(RNG.uniform(-0.4, 0.4, 2)),
                       tuple(RNG.uniform(-0.4, 0.4, 2)))


def _ref(t):
    z = RNG.uniform(-0.2, 0.2, 6)
    z[2] += 1.0
    return References(t, tuple(z), tuple(RNG.uniform(-0.3, 0.3, 6)),
                      tuple(RNG.uniform(-0.5, 0.5, 6)), np.zeros(6))


def test_configured_readings(load):
    """The configured readings are those docs/stwca-analysis.md states.

    The readings docs/stwca-analysis.md states: every switch off, Table II's epsilon
    read as 0.01 for roll, pitch, q1, q2 and 0.1 for z and yaw.
    """
    for law in ('stwca', 'pid'):
        p = load(controller=law)
        assert p['control.mass_model'] == 'uav_and_links'
        assert p['control.thrust_filter'] == 0.0
        assert p['clik.rate_filter'] == 0.0
        assert model_mass(p) == p['uav.mass'] + 2.0 * p['arm.link_mass'] == 2.2
    assert load(controller='pid')['control.pid.feedforward'] == 'none'
    s = load(controller='stwca')
    assert {lp: s[f'control.stwca.{lp}.epsilon'] for lp in ('z', 'roll', 'pitch', 'yaw', 'q1',
                                                            'q2')} == {
        'z': 0.1, 'roll': 0.01, 'pitch': 0.01, 'yaw': 0.1, 'q1': 0.01, 'q2': 0.01}


def test_model_mass_choices(load):
    p = load()
    assert model_mass({**p, 'control.mass_model': 'uav'}) == p['uav.mass'] == 2.0
    with pytest.raises(ValueError, match='control.mass_model'):
        model_mass({**p, 'control.mass_model': 'total'})


@pytest.mark.parametrize('law', ['stwca', 'pid'])
def test_mass_model_sets_the_hover_thrust(load, law):
    """At rest on the reference, eq. 28 gives U1 = m g with the model's mass."""
    meas = Measurement(0.0, (0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 2,
                       (0.0,) * 2)
    ref = References(0.0, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0), (0.0,) * 6, (0.0,) * 6, np.zeros(6))
    for choice, mass in (('uav_and_links', 2.2), ('uav', 2.0)):
        p = load(controller=law, **{'control.mass_model': choice})
        U = QuadController(p, H).step(meas, ref)
        assert math.isclose(U[0], mass * p['gravity'], rel_tol=1e-12), (choice, U[0])
    # and a live change takes effect at the next tick
    p = load(controller=law)
    c = QuadController(p, H)
    c.set_params({**p, 'control.mass_model': 'uav'})
    assert math.isclose(c.step(meas, ref)[0], 2.0 * p['gravity'], rel_tol=1e-12)


def test_low_pass_off_is_the_input_and_on_is_the_exact_first_order_lag():
    off = LowPass(0.0, H)
    x = np.array([1.5, -2.0])
    assert off(x) is x
    f = LowPass(0.02, H)
    assert f(0.0) == 0.0  # the first sample sets the state
    ys = [f(1.0) for _ in range(40)]
    expect = [1.0 - math.exp(-(k + 1) * H / 0.02) for k in range(40)]
    np.testing.assert_allclose(ys, expect, rtol=1e-12)


def test_thrust_filter_builds_eq22_from_the_low_passed_U1(load):
    """With the filter, eq. 22 divides by the low-passed U1, not the commanded one.

    phi_d, theta_d of eq. 22 are m / U1 times the outer loops' output: with the filter,
    U1 there is the low-pass of the U1s commanded so far (and the commanded U1 is not
    changed).
    """
    tau = 0.01
    a = 1.0 - math.exp(-H / tau)
    for law in ('stwca', 'pid'):
        plain = QuadController(load(controller=law), H)
        filt = QuadController(load(controller=law, **{'control.thrust_filter': tau}), H)
        u1f = None
        for k in range(6):
            meas, ref = _meas(k * H), _ref(k * H)
            U0, U1 = plain.step(meas, ref), filt.step(meas, ref)
            assert U0[0] == U1[0]  # eq. 28 does not use phi_d, theta_d
            u1f = U0[0] if u1f is None else u1f + a * (U0[0] - u1f)
            assert math.isclose(filt.phi_d * u1f, plain.phi_d * U0[0], rel_tol=1e-12)
            assert math.isclose(filt.theta_d * u1f, plain.theta_d * U0[0], rel_tol=1e-12)
            if k:
                assert filt.phi_d != plain.phi_d


def test_pid_feedforward_full_adds_the_model_terms(load):
    """'full' adds feed-forward to U1 and the terms of eqs. 31-33 to U2..U4.

    'full' adds m a_z,r / (cos theta cos phi) to U1, the yaw reference acceleration and
    the gyroscopic terms of eqs. 31-33 to U2..U4 (on the first tick the attitude
    reference's own derivatives are zero, so those are all the difference).
    """
    p = load(controller='pid')
    Ixx, Iyy, Izz = p['uav.inertia']
    m = model_mass(p)
    meas, ref = _meas(0.0), _ref(0.0)
    phi, theta, _ = meas.euler
    dphi, dtheta, dpsi = meas.euler_rate
    full_c = QuadController({**p, 'control.pid.feedforward': 'full'}, H)
    full = full_c.step(meas, ref)
    none = QuadController(p, H).step(meas, ref)
    assert math.isclose(full[0] - none[0],
                        m * ref.zeta_ddot[2] / (math.cos(theta) * math.cos(phi)))
    assert full_c.model_based and all(lp.feedforward for lp in full_c.inner.values())
    # With no vertical reference acceleration U1, so phi_d and theta_d, are the same.
    dd = list(ref.zeta_ddot)
    dd[2] = 0.0
    ref = References(0.0, ref.zeta, ref.zeta_dot, tuple(dd), ref.kappa_d)
    full = QuadController({**p, 'control.pid.feedforward': 'full'}, H).step(meas, ref)
    none = QuadController(p, H).step(meas, ref)
    expect = np.array([0.0, -(Iyy - Izz) * dtheta * dpsi, -(Izz - Ixx) * dphi * dpsi,
                       Izz * ref.zeta_ddot[3] - (Ixx - Iyy) * dtheta * dphi])
    np.testing.assert_allclose(full - none, expect, rtol=1e-9, atol=1e-12)


def test_clik_rate_filter_feeds_the_low_passed_rates_to_the_J_beta_term(load):
    """A CLIK with the filter equals one without it fed the low-passed rates.

    A CLIK with the filter computes what one without it computes when given the
    low-passed rates instead of the measured ones.
    """
    tau = 0.01
    a = 1.0 - math.exp(-H / tau)
    p = load()
    filt, plain = Clik({**p, 'clik.rate_filter': tau}, H), Clik(p, H)
    lp = None
    for k in range(6):
        meas = _meas(k * H)
        rates = np.array(meas.euler_rate[:2])  # phi_dot, theta_dot
        lp = rates if lp is None else lp + a * (rates - lp)
        fed = Measurement(meas.t, meas.position, meas.velocity, meas.euler,
                          (lp[0], lp[1], meas.euler_rate[2]), meas.q, meas.dq)
        if k == 0:
            filt.reset(meas)
            plain.reset(meas)
        r1, r0 = filt.step(meas), plain.step(fed)
        np.testing.assert_allclose(r1.zeta_dot, r0.zeta_dot, rtol=1e-12, atol=1e-14)
    filt.set_params({**p, 'clik.rate_filter': 0.0})
    assert filt._rates.tau == 0.0


@pytest.mark.parametrize('key,value,law', [
    ('control.thrust_filter', 0.02, 'stwca'), ('clik.rate_filter', 0.02, 'stwca'),
    ('control.mass_model', 'uav', 'pid'), ('control.pid.feedforward', 'full', 'pid')])
def test_each_switch_changes_a_run_and_its_default_does_not(load, key, value, law):
    def run(**over):
        sim = Simulation(load(controller=law, **over))
        sim.run(0.3)
        return sim.trace.arrays()['q']
    base = run()
    default = load(controller=law)[key]
    np.testing.assert_array_equal(run(**{key: default}), base)
    assert np.abs(run(**{key: value}) - base).max() > 1e-9
