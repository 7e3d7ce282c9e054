"""Tests of the control laws, CLIK, the helix and the metrics against the paper's equations.

The control laws, CLIK, the helix and the metrics, each against the paper's equations
written out here at random states (eqs. 21-40, the RMSE and variation definitions).

Each quantity is computed by hand from the equation and compared with what the library
returns; the arm's computed torque (eq. 34) is compared with a Lagrangian model of the two
rods built from geometric Jacobians, and CLIK (eq. 21) with Jacobians from the hand-written
forward kinematics of test_equations_kinematics.
"""

import math

import numpy as np
import pytest

from uam_core import metrics
from uam_core.clik import Clik
from uam_core.control.computed_torque import ComputedTorque
from uam_core.control.filters import FilteredDerivative
from uam_core.control.pid import Pid
from uam_core.control.quad import QuadController
from uam_core.control.super_twisting import AdaptiveSuperTwisting, StwGains
from uam_core.kinematics import euler_rate_matrix, rot_zyx, rotation_error, wrap_angle
from uam_core.model import BETA, ZETA
from uam_core.params import ARM_LOOPS, QUAD_LOOPS
from uam_core.schedule import Simulation, build_plant, measure
from uam_core.signals import Measurement, References
from uam_core.trajectory import Helix

from test_equations_kinematics import euler_of, fk, fk_jacobian, rx, ry, rz

RNG = np.random.default_rng(2222)
INERTIA = (1.1, 1.5, 2.3)


def sgn(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def _params(load, law='stwca', **extra):
    """Return the configured parameters with unequal inertias and distinct gains per loop.

    The configured parameters with unequal inertias and distinct gains per loop, so
    that a loop, an axis or an inertia taken for another shows.
    """
    over = {'uav.inertia': INERTIA}
    for i, loop in enumerate(QUAD_LOOPS + ARM_LOOPS):
        if law == 'stwca':
            over[f'control.stwca.{loop}.k1_0'] = 0.3 + 0.17 * i
            over[f'control.stwca.{loop}.k2_0'] = 0.2 + 0.11 * i
            over[f'control.stwca.{loop}.lambda'] = 5.0 + 3.0 * i
        else:
            over[f'control.pid.{loop}.kp'] = 20.0 + 7.0 * i
            over[f'control.pid.{loop}.ki'] = 5.0 + 3.0 * i
            over[f'control.pid.{loop}.kd'] = 4.0 + 1.5 * i
    over['control.outer.x.kp'], over['control.outer.y.kp'] = 4.0, 6.5
    over['control.outer.x.ki'], over['control.outer.y.ki'] = 1.5, 2.5
    over['control.outer.x.kd'], over['control.outer.y.kd'] = 1.1, 2.3
    over.update(extra)
    return load(controller=law, **over)


def _meas(t=0.0):
    return Measurement(t, tuple(RNG.uniform(-1, 1, 3)), tuple(RNG.uniform(-0.5, 0.5, 3)),
                       tuple(RNG.uniform(-0.3, 0.3, 3)), tuple(RNG.uniform(-0.6, 0.6, 3)),
                       tuple(RNG.uniform(-0.5, 0.5, 2)), tuple(RNG.uniform(-0.5, 0.5, 2)))


def _ref(t=0.0):
    z = RNG.uniform(-1, 1, 6)
    z[2] += 1.0
    return References(t, tuple(z), tuple(RNG.uniform(-0.3, 0.3, 6)),
                      tuple(RNG.uniform(-0.5, 0.5, 6)), np.zeros(6))


class Stw:
    """Eqs. 30 and 38-40, written out (explicit Euler, first-order filtered sigma_dot)."""

    def __init__(self, p, loop, h):
        k = f'control.stwca.{loop}.'
        self.lam, self.k1, self.k2 = p[k + 'lambda'], p[k + 'k1_0'], p[k + 'k2_0']
        self.alpha, self.eps, self.tau = p[k + 'alpha'], p[k + 'epsilon'], p[k + 'tau']
        self.h, self.v, self.z = h, 0.0, None

    def __call__(self, sigma):
        c = 1.0 - math.exp(-self.h / self.tau) if self.tau > 0 else 1.0
        if self.z is None:
            self.z, sdot = sigma, 0.0
        else:
            sdot = c * (sigma - self.z) / self.h
            self.z += c * (sigma - self.z)
        u = -self.k1 * abs(sigma) ** 0.5 * sgn(sigma) + self.v  # (30)
        self.v += -self.h * self.k2 * sgn(sigma)  # (30)
        if abs(sigma) > self.eps:
            self.k1 += self.h * self.alpha / (abs(sdot) + self.eps)  # (38), (40)
            self.k2 += self.h * self.alpha / (2.0 * abs(sigma) ** 0.5)  # (39)
        else:
            self.k1 += -self.h * self.k1
            self.k2 += -self.h * self.k2
        return u


def _quad_by_hand(p, meas, ref, h, state):
    """Eqs. 22-25, 28, 31-33: U1..U4 of the STWCA quadrotor controller at one tick.

    `state` carries the outer integrals, the attitude filters and the loops between ticks.
    """
    x, y, z = meas.position
    vx, vy, vz = meas.velocity
    phi, th, psi = meas.euler
    dphi, dth, dpsi = meas.euler_rate
    zr, dzr, ddzr = ref.zeta, ref.zeta_dot, ref.zeta_ddot
    m = p['uav.mass'] + 2 * p['arm.link_mass']
    g = p['gravity']
    Ixx, Iyy, Izz = p['uav.inertia']
    loops = state.setdefault('stw', {lp: Stw(p, lp, h) for lp in QUAD_LOOPS})
    lz = loops['z'].lam
    sig_z = (vz - dzr[2]) + lz * (z - zr[2])  # (25)
    U1 = (m * (ddzr[2] - lz * (vz - dzr[2]) + loops['z'](sig_z) + g)
          / (math.cos(th) * math.cos(phi)))  # (28)
    ix, iy = state.get('ix', 0.0), state.get('iy', 0.0)
    v_phi = (p['control.outer.x.kp'] * (zr[0] - x) + p['control.outer.x.ki'] * ix
             - p['control.outer.x.kd'] * vx)  # (23)
    v_th = (p['control.outer.y.kp'] * (zr[1] - y) + p['control.outer.y.ki'] * iy
            - p['control.outer.y.kd'] * vy)  # (24)
    state['ix'], state['iy'] = ix + h * (zr[0] - x), iy + h * (zr[1] - y)
    # (22), with the controller's guard for a U1 at or below zero (a random state can ask
    # for negative thrust: which state a test draws depends on the tests run before it)
    k = m / max(U1, 1e-6 * m * g)
    phi_d = k * (math.sin(psi) * v_phi - math.cos(psi) * v_th)  # (22)
    th_d = k * (math.cos(psi) * v_phi + math.sin(psi) * v_th)  # (22)
    tau = p['control.attitude_reference_filter']
    c = 1.0 - math.exp(-h / tau)
    out = {}
    for name, val in (('phi', phi_d), ('th', th_d)):
        prev = state.get(name)
        d1 = 0.0 if prev is None else c * (val - state[name + '_z']) / h
        z_old = state.get(name + '_z')
        state[name + '_z'] = val if prev is None else z_old + c * (val - z_old)
        prev_d = state.get(name + '_d')
        d2 = 0.0 if prev_d is None else c * (d1 - state[name + '_dz']) / h
        dz_old = state.get(name + '_dz')
        state[name + '_dz'] = d1 if prev_d is None else dz_old + c * (d1 - dz_old)
        state[name], state[name + '_d'] = val, d1
        out[name] = (val, d1, d2)
    (pd, dpd, ddpd), (td, dtd, ddtd) = out['phi'], out['th']
    lr, lpi, ly = loops['roll'].lam, loops['pitch'].lam, loops['yaw'].lam
    u_r = loops['roll']((dphi - dpd) + lr * (phi - pd))
    u_p = loops['pitch']((dth - dtd) + lpi * (th - td))
    u_y = loops['yaw']((dpsi - dzr[3]) + ly * wrap_angle(psi - zr[3]))
    U2 = Ixx * (ddpd - lr * (dphi - dpd) + u_r) - (Iyy - Izz) * dth * dpsi  # (31)
    U3 = Iyy * (ddtd - lpi * (dth - dtd) + u_p) - (Izz - Ixx) * dphi * dpsi  # (32)
    U4 = Izz * (ddzr[3] - ly * (dpsi - dzr[3]) + u_y) - (Ixx - Iyy) * dth * dphi  # (33)
    return np.array([U1, U2, U3, U4]), phi_d, th_d


@pytest.mark.parametrize('eq', ['eq22', 'eq23', 'eq24', 'eq25', 'eq28', 'eq31', 'eq32', 'eq33'])
def test_quad_controller_is_eqs_22_to_33_over_several_ticks(load, eq):
    """Five ticks at random states carry every controller state from tick to tick.

    Five ticks at random states and references: the outer integrals, the attitude
    reference filters, the adapted gains and v all carried from tick to tick.
    """
    p = _params(load)
    h = 1.0 / p['rates.control']
    quad = QuadController(p, h)
    state = {}
    for k in range(5):
        meas, ref = _meas(k * h), _ref(k * h)
        U = quad.step(meas, ref)
        expected, phi_d, th_d = _quad_by_hand(p, meas, ref, h, state)
        assert quad.phi_d == pytest.approx(phi_d, rel=1e-12, abs=1e-14), eq
        assert quad.theta_d == pytest.approx(th_d, rel=1e-12, abs=1e-14), eq
        np.testing.assert_allclose(U, expected, rtol=1e-10, atol=1e-12, err_msg=f'{eq} tick {k}')
    for loop in QUAD_LOOPS:
        d = quad.diagnostics()[loop]
        assert d['k1'] == pytest.approx(state['stw'][loop].k1, rel=1e-12)
        assert d['k2'] == pytest.approx(state['stw'][loop].k2, rel=1e-12)


def test_eq22_attitude_reference_turns_with_the_yaw(load):
    """A pure x demand at psi = 90 degrees asks for roll, not pitch (eq. 22)."""
    p = _params(load)
    quad = QuadController(p, 1.0 / p['rates.control'])
    m = Measurement(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2),
                    (0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    ref = References(0.0, (1.0, 0.0, 1.0, math.pi / 2, 0.0, 0.0), (0.0,) * 6, (0.0,) * 6, None)
    U = quad.step(m, ref)
    mass = p['uav.mass'] + 2 * p['arm.link_mass']
    assert U[0] == pytest.approx(mass * p['gravity'], rel=1e-12)
    assert quad.phi_d == pytest.approx(p['control.outer.x.kp'] / p['gravity'], rel=1e-12)
    assert quad.theta_d == pytest.approx(0.0, abs=1e-15)


def test_eq26_eq29_sliding_variable_obeys_sigma_dot_equals_u_plus_disturbance(load):
    """U1 of eq. 28 in eq. 15 gives sigma_z_dot = u_z + f_Wz / m (eqs. 26, 29) at any tilt.

    U1 of eq. 28 put into eq. 15 gives sigma_z_dot = u_z + f_Wz / m (eqs. 26, 29) at
    any tilt, whatever the disturbance.
    """
    p = _params(load)
    h = 1.0 / p['rates.control']
    mass, g = p['uav.mass'] + 2 * p['arm.link_mass'], p['gravity']
    lam = p['control.stwca.z.lambda']
    for _ in range(10):
        quad = QuadController(p, h)
        meas, ref = _meas(), _ref()
        U1 = quad.step(meas, ref)[0]
        f_z = RNG.normal(0, 3.0)
        phi, th, _ = meas.euler
        zdd = U1 / mass * math.cos(th) * math.cos(phi) - g + f_z / mass  # (15)
        vz, z = meas.velocity[2], meas.position[2]
        sigma_dot = zdd - ref.zeta_ddot[2] + lam * (vz - ref.zeta_dot[2])  # (26)
        sigma = (vz - ref.zeta_dot[2]) + lam * (z - ref.zeta[2])  # (25)
        u_z = -p['control.stwca.z.k1_0'] * math.sqrt(abs(sigma)) * sgn(sigma)  # (30), v = 0
        assert sigma_dot == pytest.approx(u_z + f_z / mass, rel=1e-9, abs=1e-12)
        assert quad.diagnostics()['z']['sigma'] == pytest.approx(sigma, rel=1e-12)


def test_eq27_on_the_sliding_surface_the_error_decays_at_lambda(load):
    p = _params(load)
    h = 1.0 / p['rates.control']
    mass, g = p['uav.mass'] + 2 * p['arm.link_mass'], p['gravity']
    lam = p['control.stwca.z.lambda']
    quad = QuadController(p, h)
    e = 0.25  # exact in binary, so that sigma is exactly zero
    meas = Measurement(0.0, (0.0, 0.0, 1.0 + e), (0.0, 0.0, -lam * e), (0.0, 0.0, 0.0),
                       (0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    ref = References(0.0, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0), (0.0,) * 6, (0.0,) * 6, None)
    U1 = quad.step(meas, ref)[0]
    e_ddot = U1 / mass - g  # level: eq. 15
    assert quad.diagnostics()['z']['sigma'] == pytest.approx(0.0, abs=1e-15)
    assert e_ddot == pytest.approx(-lam * (-lam * e), rel=1e-12)  # e_dd = -lambda e_d


def test_pid_baseline_is_plain_feedback_at_the_acceleration_level(load):
    """The PID baseline is the README's law; its outer loops are eqs. 23-24.

    README: kp e + ki int(e) + kd e_dot times mass or inertia, gravity and tilt on z only,
    no feed-forward, no gyroscopic terms; the outer loops are eqs. 23-24 as for STWCA.
    """
    p = _params(load, law='pid')
    h = 1.0 / p['rates.control']
    quad = QuadController(p, h)
    mass, g = p['uav.mass'] + 2 * p['arm.link_mass'], p['gravity']
    Ixx, Iyy, Izz = INERTIA
    gains = {lp: [p[f'control.pid.{lp}.{k}'] for k in ('kp', 'ki', 'kd')] for lp in QUAD_LOOPS}
    integral = dict.fromkeys(QUAD_LOOPS, 0.0)
    outer_i = [0.0, 0.0]
    filt = {}

    def pid(loop, e, e_dot):
        kp, ki, kd = gains[loop]
        out = kp * e + ki * integral[loop] + kd * e_dot
        integral[loop] += h * e
        return out
    for k in range(3):
        meas, ref = _meas(k * h), _ref(k * h)
        U = quad.step(meas, ref)
        x, y, z = meas.position
        phi, th, psi = meas.euler
        dphi, dth, dpsi = meas.euler_rate
        zr, dzr = ref.zeta, ref.zeta_dot
        v_phi = 4.0 * (zr[0] - x) + 1.5 * outer_i[0] - 1.1 * meas.velocity[0]
        v_th = 6.5 * (zr[1] - y) + 2.5 * outer_i[1] - 2.3 * meas.velocity[1]
        outer_i[0] += h * (zr[0] - x)
        outer_i[1] += h * (zr[1] - y)
        # phi_d, theta_d (eq. 22) and their filtered rates
        c = 1.0 - math.exp(-h / p['control.attitude_reference_filter'])
        U1 = (mass * (-pid('z', z - zr[2], meas.velocity[2] - dzr[2]) + g)
              / (math.cos(th) * math.cos(phi)))
        assert U[0] == pytest.approx(U1, rel=1e-12)
        k_22 = mass / max(U1, 1e-6 * mass * g)  # eq. 22's m / U1, guarded as _quad_by_hand's
        phi_d = k_22 * (math.sin(psi) * v_phi - math.cos(psi) * v_th)
        th_d = k_22 * (math.cos(psi) * v_phi + math.sin(psi) * v_th)
        assert quad.phi_d == pytest.approx(phi_d, rel=1e-10)
        assert quad.theta_d == pytest.approx(th_d, rel=1e-10)
        rates = []
        for name, val in (('phi', phi_d), ('th', th_d)):
            if name in filt:
                rates.append(c * (val - filt[name]) / h)
                filt[name] += c * (val - filt[name])
            else:
                rates.append(0.0)
                filt[name] = val
        close = dict(rel=1e-10, abs=1e-12)
        assert U[1] == pytest.approx(-Ixx * pid('roll', phi - phi_d, dphi - rates[0]), **close)
        assert U[2] == pytest.approx(-Iyy * pid('pitch', th - th_d, dth - rates[1]), **close)
        assert U[3] == pytest.approx(-Izz * pid('yaw', wrap_angle(psi - zr[3]), dpsi - dzr[3]),
                                     **close)
        d = quad.diagnostics()
        assert d['z']['error_rate'] == meas.velocity[2] - dzr[2]
        assert d['roll']['error_rate'] == pytest.approx(dphi - rates[0], rel=1e-12, abs=1e-15)
        for loop in QUAD_LOOPS:
            assert d[loop]['integral'] == pytest.approx(integral[loop], rel=1e-12, abs=1e-15)


def test_pid_integrates_after_use():
    pid = Pid(2.0, 3.0, 5.0, 0.1)
    assert pid(1.0, 0.5) == pytest.approx(2.0 + 0.0 + 2.5)
    assert pid.integral == pytest.approx(0.1)
    assert pid(-2.0, 1.0) == pytest.approx(-4.0 + 0.3 + 5.0)
    pid.set_gains(1.0, 1.0, 1.0)
    assert pid(0.0, 0.0) == pytest.approx(pid.integral + 0.2 - 0.2)


# --- eqs. 30, 38-40: the adaptive super-twisting on its own --------------------------------

def test_eq30_super_twisting_with_fixed_gains_in_closed_form():
    """With alpha = 0 and fixed gains, the law is the plain super-twisting of a constant s.

    alpha = 0 and floor = ceiling = K: u_k = -K1 |s|^(1/2) sign(s) + v_k,
    v_k = -k h K2 sign(s) for a constant sigma s.
    """
    h, K1, K2, s = 1e-3, 2.5, 4.0, -0.36
    stw = AdaptiveSuperTwisting(StwGains(1.0, K1, K2, 0.0, 0.01, 0.01), h, 0.0, 0.0)
    for k in range(20):
        assert stw(s) == pytest.approx(-K1 * 0.6 * -1.0 - k * h * K2 * -1.0, rel=1e-12)
    # alpha = 0 outside the band: the gains stay as they are
    assert stw.k1 == K1 and stw.k2 == K2


def test_eq38_eq39_eq40_adaptation_at_random_sigma():
    p = {'control.stwca.q.lambda': 1.0, 'control.stwca.q.k1_0': 0.4,
         'control.stwca.q.k2_0': 0.3, 'control.stwca.q.alpha': 37.0,
         'control.stwca.q.epsilon': 0.05, 'control.stwca.q.tau': 0.004}
    h = 1e-3
    ours = Stw(p, 'q', h)
    stw = AdaptiveSuperTwisting(StwGains(1.0, 0.4, 0.3, 37.0, 0.05, 0.004), h)
    sigma = 0.0
    for k in range(400):
        sigma += RNG.normal(0, 0.02) + (0.3 if k % 100 < 50 else -0.3) * h * 20
        assert stw(sigma) == pytest.approx(ours(sigma), rel=1e-12, abs=1e-14), k
        assert stw.k1 == pytest.approx(ours.k1, rel=1e-12)
        assert stw.k2 == pytest.approx(ours.k2, rel=1e-12)
        assert stw.v == pytest.approx(ours.v, rel=1e-12, abs=1e-15)


def test_eq38_K1_grows_as_alpha_over_sigma_dot_plus_epsilon():
    """Outside the band on a ramp, K1 grows by h alpha / (|sigma_dot| + eps) a tick (eq. 38).

    Outside the band on a ramp sigma = s0 + a t, sigma_dot is the filtered slope
    a (1 - exp(-t/tau)) (eq. 40), and K1 grows by h alpha / (|sigma_dot| + eps) a tick:
    K1 depends on |sigma_dot|, not on |sigma|.
    """
    h, alpha, eps, tau = 1e-3, 10.0, 0.05, 0.01
    finals = {}
    for a in (0.5, -2.0, 8.0):
        stw = AdaptiveSuperTwisting(StwGains(1.0, 1.0, 1.0, alpha, eps, tau), h)
        k1 = 1.0
        for k in range(200):
            stw(1.0 + a * k * h)
            sdot = a * (1.0 - math.exp(-k * h / tau))
            assert stw.sigma_dot == pytest.approx(sdot, rel=1e-9, abs=1e-12)
            k1 += h * alpha / (abs(sdot) + eps)
            assert stw.k1 == pytest.approx(k1, rel=1e-12)
        finals[a] = stw.k1
    assert finals[0.5] > finals[-2.0] > finals[8.0]  # faster sigma: slower K1 growth


def test_eq39_K2_grows_as_alpha_over_twice_the_root_of_sigma():
    h, alpha = 1e-3, 6.0
    for s in (0.09, -0.25, 4.0):
        stw = AdaptiveSuperTwisting(StwGains(1.0, 1.0, 1.0, alpha, 0.01, 0.01), h)
        for k in range(1, 51):
            stw(s)
            assert stw.k2 == pytest.approx(1.0 + k * h * alpha / (2 * math.sqrt(abs(s))),
                                           rel=1e-12)
    # inside the band both decay: K_dot = -K
    stw = AdaptiveSuperTwisting(StwGains(1.0, 2.0, 3.0, alpha, 0.5, 0.01), h)
    for k in range(1, 11):
        stw(0.5)  # |sigma| <= epsilon is inside
        assert stw.k1 == pytest.approx(2.0 * (1 - h) ** k)
        assert stw.k2 == pytest.approx(3.0 * (1 - h) ** k)


@pytest.mark.parametrize('tau', [0.0, 0.003, 0.01, 0.05])
def test_eq40_filtered_differentiator_on_a_ramp_is_a_first_order_lag(tau):
    """The lag filter's exact discretisation matches a (1 - exp(-t/tau)) on a ramp.

    s / (tau s + 1) on a ramp of slope a gives a (1 - exp(-t/tau)): at the samples the
    exact discretisation does the same (tau = 0: the backward difference).
    """
    h, a = 1e-3, -3.0
    d = FilteredDerivative(tau, h)
    for k in range(200):
        y = d(a * k * h + 7.0)
        expected = 0.0 if k == 0 else (a if tau == 0 else a * (1 - math.exp(-k * h / tau)))
        assert y == pytest.approx(expected, rel=1e-9, abs=1e-12), k
    d.set_tau(2 * tau)
    d.reset()
    assert d(1.0) == 0.0 and d(1.0 + a * h) == pytest.approx(
        a if tau == 0 else a * (1 - math.exp(-h / (2 * tau))), rel=1e-12)
    vec = FilteredDerivative(tau, h)
    assert np.array_equal(vec(np.array([1.0, 2.0])), [0.0, 0.0])


def test_implicit_super_twisting_solves_its_own_equation():
    """The implicit super-twisting step solves Brogliato et al.'s equation.

    Brogliato et al.: s + h K1 |s|^(1/2) sign(s) + h^2 K2 sign(s) = sigma + h v, and
    u = (s - sigma) / h.
    """
    h = 2e-3
    for _ in range(50):
        k1, k2 = RNG.uniform(1, 300), RNG.uniform(1, 300)
        sigma, v = RNG.normal(0, 0.5), RNG.normal(0, 1)
        stw = AdaptiveSuperTwisting(StwGains(1.0, k1, k2, 0.0, 1e3, 0.01), h,
                                    discretisation='implicit')
        stw.v = v
        u = stw(sigma)
        s = sigma + h * u
        target = sigma + h * v
        if abs(target) <= h * h * k2:
            assert s == pytest.approx(0.0, abs=1e-12)
            assert stw.v == pytest.approx(v - h * k2 * target / (h * h * k2), rel=1e-9, abs=1e-12)
        else:
            lhs = s + h * k1 * math.sqrt(abs(s)) * sgn(s) + h * h * k2 * sgn(s)
            assert lhs == pytest.approx(target, rel=1e-9, abs=1e-12)
            assert sgn(s) == sgn(target) and stw.v == pytest.approx(v - h * k2 * sgn(s), rel=1e-12)
    with pytest.raises(ValueError, match='discretisation'):
        AdaptiveSuperTwisting(StwGains(1.0, 1, 1, 0, 1, 0.01), h, discretisation='rk4')


# --- eqs. 34-37: the arm ---------------------------------------------------------------------

def _arm_lagrangian(p, meas, nu):
    """The arm's computed torque (eq. 34) equals a Lagrangian model of the two rods.

    Gamma = M nu + C qdot + Q for the two rods on a base held still at the measured
    attitude: M from geometric Jacobians, the Coriolis term from the derivatives of M
    (Christoffel form), Q from the potential energy.
    """
    phi, th, psi = meas.euler
    RB = rz(psi) @ ry(th) @ rx(phi)
    L, m, g = p['arm.link_length'], p['arm.link_mass'], p['gravity']
    d = np.array(p['arm.link_direction'])
    i_c = p['arm.link_inertia_joint'] - m * (L / 2) ** 2
    I_link = i_c * np.eye(3) + (p['arm.link_inertia_axial'] - i_c) * np.outer(d, d)

    def parts(q):
        q1, q2 = q
        R1 = RB @ ry(q1)
        R2 = R1 @ rx(q2)
        p1 = RB @ np.array(p['arm.base_offset'])
        p2 = p1 + R1 @ (L * d)
        a1, a2 = RB @ [0.0, 1.0, 0.0], R1 @ [1.0, 0.0, 0.0]
        c1, c2 = p1 + R1 @ (L / 2 * d), p2 + R2 @ (L / 2 * d)
        Jv1 = np.column_stack((np.cross(a1, c1 - p1), np.zeros(3)))
        Jv2 = np.column_stack((np.cross(a1, c2 - p1), np.cross(a2, c2 - p2)))
        Jw1 = np.column_stack((a1, np.zeros(3)))
        Jw2 = np.column_stack((a1, a2))
        M = (m * Jv1.T @ Jv1 + m * Jv2.T @ Jv2 + Jw1.T @ (R1 @ I_link @ R1.T) @ Jw1
             + Jw2.T @ (R2 @ I_link @ R2.T) @ Jw2)
        Q = m * g * (Jv1[2] + Jv2[2])
        return M, Q

    q, dq = np.array(meas.q), np.array(meas.dq)
    M, Q = parts(q)
    h = 1e-6
    dM = [(parts(q + h * e)[0] - parts(q - h * e)[0]) / (2 * h) for e in np.eye(2)]
    Mdot = dM[0] * dq[0] + dM[1] * dq[1]
    coriolis = Mdot @ dq - 0.5 * np.array([dq @ dM[i] @ dq for i in range(2)])
    return M @ nu + coriolis + Q, M, coriolis + Q


@pytest.mark.parametrize('law', ['stwca', 'pid'])
@pytest.mark.parametrize('eq', ['eq34', 'eq35', 'eq36', 'eq37'])
def test_arm_computed_torque_is_eqs_34_to_37(load, law, eq):
    p = _params(load, law=law)
    h = 1.0 / p['rates.control']
    ct = ComputedTorque(p, h)
    loops = {lp: Stw(p, lp, h) for lp in ARM_LOOPS} if law == 'stwca' else {}
    integral = [0.0, 0.0]
    for k in range(4):
        meas, ref = _meas(k * h), _ref(k * h)
        gamma = ct.step(meas, ref)
        nu = np.zeros(2)
        for i, lp in enumerate(ARM_LOOPS):
            e, e_dot = meas.q[i] - ref.zeta[4 + i], meas.dq[i] - ref.zeta_dot[4 + i]
            if law == 'stwca':
                lam = loops[lp].lam
                sigma = e_dot + lam * e  # (37)
                nu[i] = ref.zeta_ddot[4 + i] - lam * e_dot + loops[lp](sigma)  # (36)
            else:
                kp, ki, kd = (p[f'control.pid.{lp}.{g}'] for g in ('kp', 'ki', 'kd'))
                nu[i] = ref.zeta_ddot[4 + i] - (kp * e + ki * integral[i] + kd * e_dot)
                integral[i] += h * e
        np.testing.assert_allclose(ct.nu, nu, rtol=1e-10, atol=1e-12)
        expected, M, hq = _arm_lagrangian(p, meas, nu)
        np.testing.assert_allclose(gamma, expected, rtol=1e-6, atol=1e-9)  # (34)
        np.testing.assert_allclose(np.linalg.solve(M, gamma - hq), nu,
                                   rtol=1e-5, atol=1e-7)  # (35)
    if law == 'stwca':
        for lp, d in ct.diagnostics().items():
            assert d['k1'] == pytest.approx(loops[lp].k1, rel=1e-12)


# --- eq. 21: CLIK ----------------------------------------------------------------------------

@pytest.mark.parametrize('trial', range(4))
def test_eq21_clik_is_the_damped_least_squares_law(load, trial):
    p = load()
    h = 1.0 / p['rates.control']
    clik = Clik(p, h)
    meas = _meas()
    clik.reset(meas)
    zr = RNG.uniform(-0.5, 0.5, 6)
    zr[2] += 1.0
    clik.zeta_r = zr.copy()
    t = RNG.uniform(0.0, 20.0)
    meas.t = t
    ref = clik.step(meas)
    phi, th, _ = meas.euler
    dphi, dth, _ = meas.euler_rate
    q8 = np.array([zr[0], zr[1], zr[2], zr[3], th, phi, zr[4], zr[5]])
    pos, R = fk(p, q8)
    kappa_r = np.array([*pos, *euler_of(R)])
    kd, kd_dot = clik.helix(t)
    e = kd - kappa_r
    e[3:] = [wrap_angle(a) for a in e[3:]]
    J = fk_jacobian(p, q8)
    Jz, Jb = J[:, list(ZETA)], J[:, list(BETA)]
    w = kd_dot + np.array(p['clik.gain']) * e
    T = euler_rate_matrix(kappa_r[3], kappa_r[4], kappa_r[5])
    twist = np.concatenate((w[:3], T @ np.array([w[5], w[4], w[3]])))  # T(eta_T,r) (kd_dot + K e)
    mu2 = p['clik.damping'] ** 2
    b = twist - Jb @ np.array([dth, dphi])
    zeta_dot = Jz.T @ np.linalg.solve(Jz @ Jz.T + mu2 * np.eye(6), b)
    np.testing.assert_allclose(ref.zeta_dot, zeta_dot, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ref.zeta, zr, atol=0)
    np.testing.assert_allclose(ref.kappa_d, kd, atol=0)
    np.testing.assert_allclose(clik.error, e, atol=1e-10)
    np.testing.assert_allclose(clik.zeta_r, zr + h * ref.zeta_dot, atol=1e-15)  # forward Euler
    assert ref.t == t and np.all(ref.zeta_ddot == 0.0)  # the filter starts at rest
    # the next tick: zeta_r_ddot is the filtered difference of zeta_r_dot
    meas.t = t + h
    ref2 = clik.step(meas)
    c = 1.0 - math.exp(-h / p['clik.acceleration_filter'])
    np.testing.assert_allclose(ref2.zeta_ddot, c * (ref2.zeta_dot - ref.zeta_dot) / h,
                               rtol=1e-9, atol=1e-9)


def test_eq21_clik_tracks_the_helix_in_closed_loop(load):
    """With measured theta, phi at zero, zeta_r's forward kinematics follows kappa_d."""
    p = load()
    h = 1.0 / p['rates.control']
    clik = Clik(p, h)
    meas = measure(build_plant(p), 0.0)
    clik.reset(meas)
    for k in range(2000):
        meas.t = k * h
        clik.step(meas)
    assert np.abs(clik.error).max() < 2e-3
    np.testing.assert_allclose(clik.helix.origin, clik.kin.kappa(meas.q8()), atol=0)


# --- the helix -------------------------------------------------------------------------------

@pytest.fixture
def helix(load):
    p = load()
    hx = Helix(p)
    origin = np.array([0.3, -0.2, 0.6, 0.05, -0.1, 0.4])
    hx.start(origin)
    return p, hx, origin


def test_helix_radius_period_climb_and_amplitudes(helix):
    p, hx, o = helix
    R, P, climb = p['helix.radius'], p['helix.period'], p['helix.climb_rate']
    assert (R, P, climb, p['helix.ramp_time']) == (0.5, 10.0, 0.02, 3.0)  # README: the helix
    center = np.array([o[0] - R, o[1]])
    for t in np.linspace(0.0, 40.0, 81):
        k, _ = hx(t)
        assert np.hypot(*(k[:2] - center)) == pytest.approx(R, rel=1e-12)
    T = p['helix.ramp_time']
    for t in np.linspace(T, 30.0, 17):
        k0, v0 = hx(t)
        k1, v1 = hx(t + P)
        np.testing.assert_allclose(k1 - k0, [0, 0, climb * P, 0, 0, 0], atol=1e-12)
        np.testing.assert_allclose(v1, v0, atol=1e-12)
        assert v0[2] == pytest.approx(climb)
        assert np.hypot(v0[0], v0[1]) == pytest.approx(2 * math.pi * R / P, rel=1e-12)  # 0.31 m/s
        # counter-clockwise seen from above
        assert np.cross([*(k0[:2] - center), 0], [v0[0], v0[1], 0])[2] > 0
    ks = np.array([hx(t)[0] for t in np.linspace(T, T + P, 2001)])
    s = 2 * math.pi * (np.linspace(T, T + P, 2001) - T / 2) / P
    np.testing.assert_allclose(ks[:, 3] - o[3], p['helix.roll_amplitude'] * np.sin(s), atol=1e-12)
    np.testing.assert_allclose(ks[:, 4] - o[4], p['helix.pitch_amplitude'] * (1 - np.cos(s)),
                               atol=1e-12)
    np.testing.assert_allclose(ks[:, 5] - o[5], p['helix.yaw_amplitude'] * np.sin(s), atol=1e-12)


def test_helix_velocity_and_acceleration_match_its_position(helix):
    _, hx, _ = helix
    d = 1e-5
    for t in [*RNG.uniform(0.0, 30.0, 40), 1.5, 2.999, 3.0, 3.001]:
        fd = (hx(t + d)[0] - hx(t - d)[0]) / (2 * d)
        np.testing.assert_allclose(hx(t)[1], fd, atol=1e-8)
    # the acceleration (the derivative of kappa_d_dot) is continuous through the ramp's end
    acc = lambda t: (hx(t + d)[1] - hx(t - d)[1]) / (2 * d)  # noqa: E731
    np.testing.assert_allclose(acc(3.0 - 1e-4), acc(3.0 + 1e-4), atol=1e-3)


def test_helix_ramp_starts_at_rest_from_the_hover_pose(helix):
    p, hx, o = helix
    k, v = hx(0.0)
    np.testing.assert_allclose(k, o, atol=0)
    np.testing.assert_allclose(v, 0.0, atol=0)
    np.testing.assert_allclose(hx(-1.0)[0], o, atol=0)
    d = 1e-4
    np.testing.assert_allclose((hx(d)[1] - hx(0.0)[1]) / d, 0.0, atol=1e-6)  # no jerk at t = 0
    # the phase is w g(t), g the integral of the quintic ramp: g(T) = T / 2
    T = p['helix.ramp_time']
    k, _ = hx(T)
    s = 2 * math.pi * (T / 2) / p['helix.period']
    assert k[1] - o[1] == pytest.approx(p['helix.radius'] * math.sin(s), rel=1e-12)
    assert k[2] - o[2] == pytest.approx(p['helix.climb_rate'] * T / 2, rel=1e-12)
    # without a ramp the helix is at full speed at once
    hx.ramp = 0.0
    assert hx(1.0)[1][2] == pytest.approx(p['helix.climb_rate'])


# --- metrics: theta_e per sample, RMSE, variation, normalisation ----------------------------

def test_rmse_and_variation_definitions():
    x = RNG.normal(size=101)
    assert metrics.rmse(x) == pytest.approx(math.sqrt(sum(v * v for v in x) / len(x)), rel=1e-14)
    assert metrics.rmse([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))
    assert math.isnan(metrics.rmse([]))
    u = RNG.normal(size=(50, 6))
    tv = [sum(abs(u[k + 1, j] - u[k, j]) for k in range(49)) for j in range(6)]
    np.testing.assert_allclose(metrics.total_variation(u), tv, rtol=1e-13)
    np.testing.assert_array_equal(metrics.total_variation(u[:1]), np.zeros(6))
    assert metrics.normalise({'stwca': 2.0, 'pid': 8.0}) == {'stwca': 0.25, 'pid': 1.0}
    assert metrics.normalise({'stwca': 0.2, 'pid': 0.5}) == {'stwca': 0.4, 'pid': 1.0}
    np.testing.assert_array_equal(metrics.total_variation([[1.0, 2.0], [4.0, 0.0]]), [3.0, 2.0])
    assert metrics.normalise({'a': 0.0, 'b': 0.0}) == {'a': 0.0, 'b': 0.0}
    assert metrics.normalise({}) == {}


def test_tracking_errors_and_summary():
    n = 30
    p_des, p_act = RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3))
    eul = RNG.uniform(-1, 1, (n, 3))
    R_act = np.array([rot_zyx(*RNG.uniform(-1, 1, 3)) for _ in range(n)])
    e_pos, e_rot = metrics.tracking_errors(p_des, eul, p_act, R_act)
    np.testing.assert_allclose(e_pos, [math.dist(a, b) for a, b in zip(p_des, p_act)], rtol=1e-13)
    np.testing.assert_allclose(e_rot, [rotation_error(R, rot_zyx(*e)) for R, e in zip(R_act, eul)])
    u = RNG.normal(size=(n, 6))
    s = metrics.summary(e_pos, e_rot, u)
    assert s['pos_rmse'] == metrics.rmse(e_pos) and s['rot_rmse'] == metrics.rmse(e_rot)
    assert s['pos_max'] == e_pos.max() and s['rot_max'] == e_rot.max()
    assert list(s['variation']) == ['U1', 'U2', 'U3', 'U4', 'tau1', 'tau2']
    assert list(s['variation'].values()) == pytest.approx(list(metrics.total_variation(u)))
    empty = metrics.summary(np.zeros(0), np.zeros(0), np.zeros((0, 6)))
    assert math.isnan(empty['pos_max']) and math.isnan(empty['rot_max'])


# --- the schedule ----------------------------------------------------------------------------

def test_schedule_measures_controls_holds_and_integrates_in_that_order(load):
    """A tick of docs/design.md section 6, replayed by hand with fresh blocks.

    docs/design.md section 6, replayed by hand with fresh blocks: at t_k the state is
    measured, CLIK and both controllers compute from it, the plant holds the commands for
    n physics steps. Control at 500 Hz, physics at 1 kHz (n = 2).
    """
    p = load(scenario='uav_force_x', **{'rates.control': 500.0, 'scenario.uav_force_start': 0.004})
    sim = Simulation(p)
    assert sim.substeps == 2 and sim.tc == 0.002
    res = sim.run(0.02)
    tr = sim.trace.arrays()
    plant = build_plant(p)
    clik, quad, arm = Clik(p, sim.tc), QuadController(p, sim.tc), ComputedTorque(p, sim.tc)
    for k in range(10):
        t = k * sim.tc
        assert tr['t'][k] == t
        meas = measure(plant, t)
        np.testing.assert_array_equal(tr['q'][k], meas.q8())
        ref = clik.step(meas).wire()
        wrench, effort = quad.step(meas, ref), arm.step(meas, ref)
        np.testing.assert_array_equal(tr['wrench_cmd'][k], wrench)
        np.testing.assert_array_equal(tr['effort'][k], effort)
        np.testing.assert_array_equal(tr['zeta_r'][k], ref.zeta)
        plant.set_commands(wrench, effort, [1.5, 0.0, 0.0] if t >= 0.004 else [0.0, 0.0, 0.0])
        np.testing.assert_array_equal(tr['wrench'][k], plant.wrench)
        plant.step()
        plant.step()
    np.testing.assert_array_equal(sim.plant.x, plant.x)
    assert res['sim_time'] == pytest.approx(0.02) and res['steps'] == 20
    assert tr['gains'][-1][0] != p['control.stwca.z.k1_0']  # the STWCA gains are recorded


def test_eq21_clik_starts_from_the_measured_configuration(load):
    """zeta_r(0) = [x y z psi q1 q2] of the measurement; the helix starts at its kappa."""
    p = load()
    clik = Clik(p, 1.0 / p['rates.control'])
    meas = _meas()
    clik.reset(meas)
    q8 = meas.q8()
    np.testing.assert_array_equal(clik.zeta_r, q8[[0, 1, 2, 3, 6, 7]])
    pos, R = fk(p, q8)
    np.testing.assert_allclose(clik.helix.origin, [*pos, *euler_of(R)], atol=1e-10)
    fresh = Clik(p, 1.0 / p['rates.control'])
    ref = fresh.step(meas)  # the first step resets from its measurement
    np.testing.assert_array_equal(ref.zeta, q8[[0, 1, 2, 3, 6, 7]])


def test_super_twisting_at_sigma_zero_and_inside_the_implicit_band():
    """On the surface sign(0) = 0; inside its band the implicit law sets s = 0.

    sign(0) = 0: on the surface u = v and v does not move (eq. 30); implicit inside
    its band |sigma + h v| <= h^2 K2: s = 0 and sign(s) the set value (sigma + h v)/(h^2 K2).
    """
    h = 1e-3
    stw = AdaptiveSuperTwisting(StwGains(1.0, 2.0, 3.0, 0.0, 0.01, 0.01), h, 0.0, 0.0)
    for _ in range(5):
        assert stw(0.0) == 0.0 and stw.v == 0.0
    stw.v = 0.4
    assert stw(0.0) == 0.4 and stw.v == 0.4
    h = 2e-3
    imp = AdaptiveSuperTwisting(StwGains(1.0, 50.0, 200.0, 0.0, 1e3, 0.01), h,
                                discretisation='implicit')
    imp.v = 0.1
    sigma = -h * 0.1 + 0.3 * h * h * 200.0  # target = 0.3 of the band
    u = imp(sigma)
    assert sigma + h * u == pytest.approx(0.0, abs=1e-15)
    assert imp.v == pytest.approx(0.1 - h * 200.0 * 0.3, rel=1e-9)


def test_gain_ceiling_below_one_and_the_discretisation_option(load):
    h = 1e-3
    stw = AdaptiveSuperTwisting(StwGains(1.0, 0.1, 0.1, 500.0, 0.01, 0.01), h, gain_ceiling=0.5)
    for _ in range(50):
        stw(1.0)
    assert stw.k1 == 0.5 and stw.k2 == 0.5
    p = load(**{'control.stwca.discretisation': 'implicit'})
    quad = QuadController(p, h)
    assert all(loop.stw.implicit for loop in quad.inner.values())
    assert not any(loop.stw.implicit for loop in QuadController(load(), h).inner.values())


def test_eq22_guard_against_no_thrust(load):
    """With no thrust asked, eq. 22's guard keeps phi_d and theta_d finite.

    Eq. 22 needs U1 != 0: with no thrust asked (far above the reference) the guard
    m / max(U1, 1e-6 m g) keeps phi_d and theta_d finite.
    """
    p = _params(load, law='pid')  # z error 49 m: kp e far above g
    quad = QuadController(p, 1.0 / p['rates.control'])
    m = Measurement(0.0, (0.3, 0.0, 50.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                    (0.0, 0.0), (0.0, 0.0))
    ref = References(0.0, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0), (0.0,) * 6, (0.0,) * 6, None)
    U1 = quad.step(m, ref)[0]
    assert U1 < 0.0
    g = p['gravity']
    v_theta = p['control.outer.y.kp'] * 0.0
    v_phi = p['control.outer.x.kp'] * (0.0 - 0.3)
    assert quad.phi_d == pytest.approx(1.0 / (1e-6 * g) * (0.0 * v_phi - 1.0 * v_theta), abs=1e-9)
    assert quad.theta_d == pytest.approx(1.0 / (1e-6 * g) * v_phi, rel=1e-12)


def test_helix_short_ramp_and_scenario_payload(load):
    p = load(**{'helix.ramp_time': 0.5})
    hx = Helix(p)
    hx.start(np.zeros(6))
    assert hx(0.25)[1][2] == pytest.approx(p['helix.climb_rate'] * 0.5, rel=1e-12)  # r(u=1/2)
    from uam_core.disturbance import Disturbance
    assert Disturbance(load(scenario='tip_mass', gravity=0.5)).payload_mass == pytest.approx(2.6)
