"""Tests of the plants' equations at random states against independent formulations.

The plants' equations at random states against independent formulations: the mixer from
rotor positions (section IV), eqs. 1-6 and 13-18 written out by hand, the arm's coupling
(eqs. 7-12) against the multibody plant where the two models coincide, Newton-Euler for
the multibody plant, RK4 against an accurate integrator, the motor lag in closed form.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uam_core import kinematics
from uam_core.disturbance import Disturbance
from uam_core.model import PhysicalParams, UamModel
from uam_core.plant import Mixer, MultibodyPlant, PaperPlant, PlantDiverged, make_plant
from uam_core.schedule import Simulation, build_plant

RNG = np.random.default_rng(515)
INERTIA = (1.1, 1.5, 2.3)  # unequal, so that every gyroscopic term of eqs. 4-6 is non-zero


def _phys(p, **uav):
    phys = PhysicalParams.from_params(p)
    return dataclasses.replace(phys, uav=dataclasses.replace(phys.uav, **uav)) if uav else phys


def _massless_arm(phys):
    """Links of a nanogram: the UAV alone, as eqs. 1-6 describe it."""
    arm = dataclasses.replace(phys.arm, link_mass=1e-9, link_inertia_joint=1e-9,
                              link_inertia_axial=1e-12)
    return dataclasses.replace(phys, arm=arm)


def _random_state(n=8, rate=1.0):
    q = RNG.uniform(-0.5, 0.5, n)
    q[:3] = RNG.uniform(-2, 2, 3)
    q[3] = RNG.uniform(-math.pi, math.pi)
    v = RNG.uniform(-rate, rate, n)
    return q, v


def _hand_uav(phys, q, v, U, fw):
    """Return the accelerations of eqs. 13-18 (eqs. 1-6 with fw = 0), written out.

    Eqs. 13-18 (eqs. 1-6 with fw = 0), written out: accelerations in the plant's order
    [x y z psi theta phi].
    """
    _, _, _, psi, th, ph = q[:6]
    _, _, _, dpsi, dth, dph = v[:6]
    m, g = phys.uav.mass, phys.gravity
    Ixx, Iyy, Izz = phys.uav.inertia
    U1, U2, U3, U4 = U
    S, C = math.sin, math.cos
    xdd = U1 / m * (C(psi) * S(th) * C(ph) + S(psi) * S(ph)) + fw[0] / m  # (1), (13)
    ydd = U1 / m * (S(psi) * S(th) * C(ph) - C(psi) * S(ph)) + fw[1] / m  # (2), (14)
    zdd = U1 / m * C(th) * C(ph) - g + fw[2] / m  # (3), (15)
    phdd = U2 / Ixx + (Iyy - Izz) / Ixx * dth * dpsi  # (4), (16)
    thdd = U3 / Iyy + (Izz - Ixx) / Iyy * dph * dpsi  # (5), (17)
    psdd = U4 / Izz + (Ixx - Iyy) / Izz * dph * dth  # (6), (18)
    return np.array([xdd, ydd, zdd, psdd, thdd, phdd])


# --- the mixer -----------------------------------------------------------------------------

def test_mixer_wrench_from_rotor_positions_and_spin_directions(load):
    """The '+' mixer: rotor positions, thrusts and drag torques as the README states.

    '+' layout: rotor i at l (cos, sin)(i-1) 90 degrees, thrust b W^2 along z_B, drag
    torque d W^2 about -z_B for rotors 1 and 3, +z_B for 2 and 4 (README).
    """
    uav = _phys(load()).uav
    mix = Mixer(uav)
    b, d, arm = uav.thrust_coefficient, uav.drag_coefficient, uav.rotor_arm_length
    pos = [np.array([arm, 0, 0]), np.array([0, arm, 0]), np.array([-arm, 0, 0]),
           np.array([0, -arm, 0])]
    spin = [-1.0, 1.0, -1.0, 1.0]
    for _ in range(20):
        W = RNG.uniform(uav.rotor_speed_min, uav.rotor_speed_max, 4)
        force = sum(b * w * w for w in W)
        torque = sum(np.cross(r, [0.0, 0.0, b * w * w]) + np.array([0, 0, s * d * w * w])
                     for r, w, s in zip(pos, W, spin))
        np.testing.assert_allclose(mix.wrench(W), [force, *torque], rtol=1e-12, atol=1e-12)
        # and back: a wrench the rotors can give is given exactly
        np.testing.assert_allclose(mix.rotor_speeds(mix.wrench(W)), W, rtol=1e-9)
        np.testing.assert_allclose(mix.rotor_speeds(list(mix.wrench(W))), W, rtol=1e-9)


def test_mixer_saturation_order_yaw_then_tilt_then_thrust(load):
    uav = _phys(load()).uav
    mix = Mixer(uav)
    lo, hi = uav.rotor_speed_min, uav.rotor_speed_max
    for _ in range(200):
        U = np.array([RNG.uniform(-10, 120), *RNG.normal(0, [3.0, 3.0, 1.0])])
        W = mix.rotor_speeds(U)
        assert np.all(W >= lo - 1e-9) and np.all(W <= hi + 1e-9)
        out = mix.wrench(W)
        top = 4 * uav.thrust_coefficient * hi * hi
        # thrust: exact, or clamped to what four rotors give
        assert out[0] == pytest.approx(min(max(U[0], 4 * uav.thrust_coefficient * lo * lo), top),
                                       rel=1e-9, abs=1e-9)
        # roll and pitch: scaled by one factor in [0, 1]
        s = np.hypot(*out[1:3]) / max(np.hypot(*U[1:3]), 1e-300)
        assert -1e-9 <= s <= 1 + 1e-9
        np.testing.assert_allclose(out[1:3], s * U[1:3], atol=1e-9)
        # yaw: scaled in [0, 1]; given up first: a yaw demand never costs roll or pitch
        sy = out[3] / U[3]
        assert -1e-9 <= sy <= 1 + 1e-9
        if s < 1 - 1e-9:
            no_yaw = mix.wrench(mix.rotor_speeds(np.array([*U[:3], 0.0])))
            np.testing.assert_allclose(out[1:3], no_yaw[1:3], rtol=1e-9, atol=1e-9)
        if sy < 1 - 1e-9:  # yaw cut only as far as a rotor reaches a limit
            assert np.min(np.abs(np.concatenate((W - lo, W - hi)))) < 1e-6 * hi
    # hover thrust with a small yaw torque is not touched
    U = np.array([21.582, 0.0, 0.0, 0.2])
    np.testing.assert_allclose(mix.wrench(mix.rotor_speeds(U)), U, rtol=1e-12, atol=1e-12)


# --- eqs. 1-6 and 13-18: the paper plant with a massless arm --------------------------------

EQS = {'eq1': 0, 'eq2': 1, 'eq3': 2, 'eq6': 3, 'eq5': 4, 'eq4': 5,
       'eq13': 0, 'eq14': 1, 'eq15': 2, 'eq18': 3, 'eq17': 4, 'eq16': 5}


@pytest.mark.parametrize('eq', list(EQS))
def test_paper_plant_uav_equations(load, eq):
    phys = _massless_arm(_phys(load(), inertia=INERTIA))
    plant = make_plant('paper', phys, period=1e-3)
    assert isinstance(plant, PaperPlant) and plant.kind == 'paper'
    with_force = int(eq[2:]) >= 13
    for _ in range(5):
        q, v = _random_state()
        U = np.array([RNG.uniform(5, 40), *RNG.normal(0, 0.5, 3)])
        fw = RNG.normal(0, 2.0, 3) if with_force else np.zeros(3)
        plant.set_commands(U, [0.0, 0.0], fw)
        a = plant.f(np.concatenate((q, v)))
        np.testing.assert_allclose(a[:8], v, atol=0)
        expected = _hand_uav(phys, q, v, plant.wrench, fw)
        i = EQS[eq]
        assert a[8 + i] == pytest.approx(expected[i], rel=1e-6, abs=1e-7), (eq, a[8:14], expected)


# --- eqs. 7-12: the arm's reaction on the UAV ----------------------------------------------

@pytest.mark.parametrize('eq', ['eq7', 'eq8', 'eq9', 'eq10', 'eq11', 'eq12'])
def test_paper_plant_arm_coupling_equals_the_exact_dynamics_where_they_coincide(load, eq):
    """Level and not rotating, eqs. 13-18 with the RNE base wrench give the accelerations.

    Level (phi = theta = 0) and not rotating, Euler rates are body rates and their
    derivatives are the body's angular acceleration, so eqs. 13-18 with the RNE base wrench
    (eqs. 8-12) and the arm's eq. 7 must give the multibody plant's accelerations exactly,
    whatever the arm, the yaw, the UAV's velocity, the thrust and the joint torques.
    """
    phys = _phys(load(), inertia=INERTIA)
    paper = make_plant('paper', phys, period=1e-3)
    exact = make_plant('multibody', phys, period=1e-3)
    assert isinstance(paper, PaperPlant) and isinstance(exact, MultibodyPlant)
    for _ in range(5):
        q, v = _random_state(rate=2.0)
        q[4] = q[5] = 0.0
        v[3:6] = 0.0
        U = np.array([RNG.uniform(10, 40), *RNG.normal(0, 0.5, 3)])
        tau = RNG.normal(0, 0.2, 2)
        fw = RNG.normal(0, 2.0, 3)
        x = np.concatenate((q, v))
        for plant in (paper, exact):
            plant.set_commands(U, tau, fw)
        a_paper, a_exact = paper.f(x), exact.f(x)
        np.testing.assert_allclose(a_paper, a_exact, rtol=1e-9, atol=1e-9)
        # and the arm's reaction is not negligible there: the UAV alone differs
        alone = _hand_uav(phys, q, v, paper.wrench, fw)
        assert np.abs(a_paper[8:14] - alone).max() > 1e-2


# --- the multibody plant is Newton-Euler for the UAV ----------------------------------------

@pytest.mark.parametrize('trial', range(4))
def test_multibody_plant_is_newton_euler_for_a_uav_with_a_massless_arm(load, trial):
    """The base's Newton-Euler equations in the body frame give the plant's accelerations.

    m xi_dd = R e3 U1 + f_W - m g e3 and I w_dot + w x I w = [U2 U3 U4] in the body
    frame; Euler accelerations from w_dot = E eta_dd + E_dot eta_d (E by finite differences
    of the body rates).
    """
    phys = _massless_arm(_phys(load(), inertia=INERTIA))
    plant = make_plant('multibody', phys, period=1e-3)
    q, v = _random_state()
    U = np.array([RNG.uniform(10, 40), *RNG.normal(0, 0.5, 3)])
    fw = RNG.normal(0, 2.0, 3)
    plant.set_commands(U, [0.0, 0.0], fw)
    a = plant.f(np.concatenate((q, v)))
    psi, th, ph = q[3:6]
    eta, deta = np.array([ph, th, psi]), np.array([v[5], v[4], v[3]])
    R = kinematics.rot_zyx(ph, th, psi)
    m, g = phys.uav.mass, phys.gravity
    Uw = plant.wrench
    xi_dd = (R[:, 2] * Uw[0] + fw) / m - np.array([0, 0, g])
    J = np.diag(INERTIA)
    w = np.array(kinematics.body_rates_from_euler(*eta, *deta))
    w_dot = np.linalg.solve(J, Uw[1:] - np.cross(w, J @ w))

    def body(e, de):
        return np.array(kinematics.body_rates_from_euler(*e, *de))
    E = np.column_stack([body(eta, np.eye(3)[i]) for i in range(3)])
    h = 1e-6
    E_dot_deta = (body(eta + h * deta, deta) - body(eta - h * deta, deta)) / (2 * h)
    eta_dd = np.linalg.solve(E, w_dot - E_dot_deta)
    np.testing.assert_allclose(a[8:11], xi_dd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(a[11:14], eta_dd[::-1], rtol=1e-6, atol=1e-6)


# --- integration, motor lag, commands --------------------------------------------------------

@pytest.mark.parametrize('kind', ['multibody', 'paper'])
def test_rk4_step_matches_an_accurate_integrator(load, kind):
    plant = make_plant(kind, _phys(load()), period=1e-3)
    q, v = _random_state()
    plant.reset(q, v)
    plant.set_commands([30.0, 0.4, -0.3, 0.1], [0.05, -0.04], [1.0, -0.5, 0.3])
    x0 = plant.x.copy()
    for _ in range(10):
        plant.step()
    ref = solve_ivp(lambda t, x: plant.f(x), (0.0, 0.01), x0, method='DOP853', rtol=1e-13,
                    atol=1e-13).y[:, -1]
    np.testing.assert_allclose(plant.x, ref, atol=1e-10)
    assert np.abs(plant.x - x0).max() > 1e-3  # it moved


def test_motor_lag_in_closed_form(load):
    tm = 0.02
    plant = make_plant('multibody', _phys(load(), motor_time_constant=tm), period=1e-3)
    plant.reset(np.array([0, 0, 1.0, 0, 0, 0, 0, 0]))
    hover = plant.hover_wrench()
    plant.set_commands(hover, [0.0, 0.0])
    plant.spin_up()
    w0 = plant.speeds.copy()
    np.testing.assert_allclose(plant.mixer.wrench(w0), hover, rtol=1e-12, atol=1e-12)
    plant.set_commands(hover + np.array([4.0, 0.1, 0.0, 0.0]), [0.0, 0.0])
    w_cmd = plant.speeds_cmd.copy()
    np.testing.assert_allclose(plant.speeds, w0)  # a lagging rotor does not jump
    h = plant.h
    for k in range(1, 6):
        plant.step()
        np.testing.assert_allclose(plant.speeds, w_cmd + (w0 - w_cmd) * math.exp(-k * h / tm),
                                   rtol=1e-12)
        mid = w_cmd + (w0 - w_cmd) * math.exp(-(k - 0.5) * h / tm)
        np.testing.assert_allclose(plant.wrench, plant.mixer.wrench(mid), rtol=1e-12, atol=1e-12)


def test_commands_are_held_and_the_state_padded(load):
    p = load()
    plant = make_plant('multibody', _phys(p), period=1e-3, lock_arm=True)
    assert plant.n == 6 and plant.model.nq == 6
    plant.reset(np.arange(8.0), np.arange(8.0) + 10)
    np.testing.assert_array_equal(plant.q_full(), [0, 1, 2, 3, 4, 5, 0, 0])
    np.testing.assert_array_equal(plant.v_full(), [10, 11, 12, 13, 14, 15, 0, 0])
    plant.set_commands(plant.hover_wrench(), [0.0, 0.0], [1.0, 2.0, 3.0])
    plant.set_commands(plant.hover_wrench(), [0.0, 0.0])  # no force given: the last held
    np.testing.assert_array_equal(plant.force_world, [1.0, 2.0, 3.0])
    free = make_plant('multibody', _phys(p), period=1e-3)
    free.set_commands(free.hover_wrench(), [0.1, -0.2], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(free._tau, [1.0, 2.0, 3.0, 0, 0, 0, 0.1, -0.2])
    np.testing.assert_array_equal(free.effort, [0.1, -0.2])
    free.x[3] = math.nan
    with pytest.raises(PlantDiverged, match='multibody plant'):
        free.step()


def test_hover_wrench_holds_the_plant_still(load):
    p = load(scenario='tip_mass')
    for kind in ('multibody', 'paper'):
        payload = Disturbance(p).payload_mass
        assert payload == pytest.approx(1.3 / p['gravity'], rel=1e-12)
        plant = make_plant(kind, _phys(p), period=1e-3, payload_mass=payload)
        m = p['uav.mass'] + 2 * p['arm.link_mass']
        assert plant.model.total_mass == pytest.approx(m + payload, rel=1e-12)
        np.testing.assert_allclose(plant.hover_wrench(), [(m + payload) * p['gravity'], 0, 0, 0])
        np.testing.assert_allclose(plant.nominal_hover_wrench(), [m * p['gravity'], 0, 0, 0])
        plant.reset(np.array([0, 0, 1.0, 0.3, 0, 0, 0, 0]))
        plant.set_commands(plant.hover_wrench(), [0.0, 0.0])
        a = plant.f(plant.x)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)  # gravity balanced, arm hanging still


# --- the model ------------------------------------------------------------------------------

def test_model_links_are_rods_with_the_configured_inertia_about_their_joints(load):
    p = load()
    phys = _phys(p)
    model = UamModel(phys)
    inertias = model.pin.inertias
    m, L = p['arm.link_mass'], p['arm.link_length']
    links = [i for i in inertias if abs(i.mass - m) < 1e-12]
    assert len(links) == 2
    for link in links:
        np.testing.assert_allclose(link.lever, [0.0, 0.0, -L / 2], atol=1e-15)
        J = link.inertia
        # about the joint (axis normal to the rod, through the joint): I_com + m (L/2)^2
        assert J[0, 0] + m * (L / 2) ** 2 == pytest.approx(p['arm.link_inertia_joint'], rel=1e-12)
        assert J[1, 1] == pytest.approx(J[0, 0], rel=1e-12)
        assert J[2, 2] == pytest.approx(p['arm.link_inertia_axial'], abs=1e-15)
    uav = [i for i in inertias if abs(i.mass - p['uav.mass']) < 1e-12]
    assert len(uav) == 1 and np.allclose(np.diag(uav[0].inertia), p['uav.inertia'])
    assert model.total_mass == pytest.approx(p['uav.mass'] + 2 * m, rel=1e-12)
    assert UamModel(phys, payload_mass=0.2).total_mass == pytest.approx(model.total_mass + 0.2)
    # the payload sits at the end effector: its weight is felt about joint 1 as 2 L
    bare = UamModel(phys)
    with_payload = UamModel(phys, payload_mass=0.2)
    import pinocchio as pin
    q = np.array([0, 0, 1.0, 0, 0, 0, 0.5, 0.0])
    g0 = pin.computeGeneralizedGravity(bare.pin, bare.data(), q)
    g1 = pin.computeGeneralizedGravity(with_payload.pin, with_payload.data(), q)
    assert g1[6] - g0[6] == pytest.approx(0.2 * p['gravity'] * 2 * L * math.sin(0.5), rel=1e-9)
    assert g1[2] - g0[2] == pytest.approx(0.2 * p['gravity'], rel=1e-12)


def test_model_rejects_unphysical_geometry(load):
    phys = _phys(load())
    bad = dataclasses.replace(phys, arm=dataclasses.replace(phys.arm, joint1_axis=(0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match='arm.joint1_axis'):
        UamModel(bad)
    bad = dataclasses.replace(phys, arm=dataclasses.replace(phys.arm, link_inertia_joint=1e-4))
    with pytest.raises(ValueError, match='link_inertia_joint'):
        UamModel(bad)
    # an unaligned axis is allowed (a general revolute joint) and is that axis
    tilted = dataclasses.replace(phys, arm=dataclasses.replace(phys.arm,
                                                               joint1_axis=(0.0, 2.0, 2.0)))
    kin = kinematics.Kinematics(UamModel(tilted))
    _, R = kin.ee_pose(np.array([0, 0, 0, 0, 0, 0, 0.4, 0.0]))
    from test_equations_kinematics import rodrigues
    np.testing.assert_allclose(R, rodrigues((0, 1, 1), 0.4), atol=1e-12)


# --- plant choice, disturbances -------------------------------------------------------------

def test_make_plant_paper_gives_the_paper_plant(load):
    phys = _phys(load())
    assert type(make_plant('paper', phys, period=1e-3)) is PaperPlant
    assert type(make_plant('multibody', phys, period=1e-3)) is MultibodyPlant
    with pytest.raises(ValueError, match="unknown plant 'rk4'"):
        make_plant('rk4', phys, period=1e-3)
    for kind in ('paper', 'multibody'):
        plant = build_plant(load(**{'scenario.plant': kind}))
        assert plant.kind == kind
        np.testing.assert_allclose(plant.q_full(), [0, 0, 1.0, 0, 0, 0, 0, 0])
        np.testing.assert_allclose(plant.wrench, plant.hover_wrench(), rtol=1e-12, atol=1e-12)
    # and the two differ where the paper's model is an approximation (rotating, tilted)
    x = np.concatenate(_random_state(rate=2.0))
    a = {k: make_plant(k, phys, period=1e-3) for k in ('paper', 'multibody')}
    for pl in a.values():
        pl.set_commands([25.0, 0.1, 0.1, 0.0], [0.0, 0.0])
    assert np.abs(a['paper'].f(x) - a['multibody'].f(x)).max() > 1e-2


def test_uav_force_x_scenario_is_1_5_N_along_world_x_from_5_s(load):
    p = load(scenario='uav_force_x')
    assert p['scenario.uav_force'] == (1.5, 0.0, 0.0) and p['scenario.uav_force_start'] == 5.0
    dist = Disturbance(p)
    assert np.array_equal(dist.force_world(0.0), [0, 0, 0])
    assert np.array_equal(dist.force_world(4.999), [0, 0, 0])
    assert np.array_equal(dist.force_world(5.0), [1.5, 0, 0])
    assert np.array_equal(dist.force_world(17.0), [1.5, 0, 0])
    assert dist.payload_mass == 0.0
    for scen in ('nominal', 'tip_mass'):
        d = Disturbance(load(scenario=scen))
        assert np.array_equal(d.force_world(10.0), [0, 0, 0])
    assert Disturbance(load(gravity=0.0)).payload_mass == 0.0


def test_the_schedule_applies_the_force_from_its_tick_on(load):
    """The force is sampled at each control tick and held from the first tick on.

    Sampled at each control tick and held: the plant gets the force from the first tick
    at or after the start (here moved to 0.005 s to keep the test short).
    """
    p = load(scenario='uav_force_x', **{'scenario.uav_force_start': 0.005})
    sim = Simulation(p)
    seen = []
    sim.listeners.append(lambda s, t, *a: seen.append((t, s.plant.force_world.copy())))
    sim.run(0.01)
    for t, f in seen:
        expected = [1.5, 0, 0] if t >= 0.005 - 1e-12 else [0, 0, 0]
        np.testing.assert_array_equal(f, expected)
    assert len(seen) == 10


@pytest.mark.parametrize('trial', range(4))
def test_paper_plant_satisfies_eqs_7_to_18_at_any_attitude(load, trial):
    """The paper plant's accelerations satisfy the arm's eq. 7 and the base's equations.

    The accelerations the paper plant returns, put back into the equations: the arm's
    eq. 7 on the moving base (RNE of the arm alone), the base wrench it needs gives the
    reaction on the UAV, f_W in the world frame (eq. 11) and tau_B in the body frame
    (eq. 12: a world moment m_W does generalized work T^T m_W on the Euler coordinates,
    tau_B = R^T m_W), and eqs. 13-18 with that reaction hold.
    """
    import pinocchio as pin
    phys = _phys(load(), inertia=INERTIA)
    plant = make_plant('paper', phys, period=1e-3)
    q, v = _random_state(rate=1.5)
    U = np.array([RNG.uniform(10, 40), *RNG.normal(0, 0.5, 3)])
    tau = RNG.normal(0, 0.2, 2)
    fw = RNG.normal(0, 2.0, 3)
    plant.set_commands(U, tau, fw)
    a = plant.f(np.concatenate((q, v)))[8:]
    U = plant.wrench  # as applied: the mixer may have given up part of the yaw torque
    arm = plant.arm_model
    need = pin.rnea(arm.pin, arm.data(), q, v, a)  # what the base and joints must supply
    np.testing.assert_allclose(need[6:8], tau, atol=1e-9)  # eq. 7: the joints' torques
    psi, th, ph = q[3:6]
    R = kinematics.rot_zyx(ph, th, psi)
    # world angular velocity per [psi theta phi] rates
    T = kinematics.euler_rate_matrix(ph, th, psi)
    f_W = -need[:3]
    m_W = -np.linalg.solve(T.T, need[3:6])
    tau_B = R.T @ m_W
    Ixx, Iyy, Izz = INERTIA
    m, g = phys.uav.mass, phys.gravity
    dpsi, dth, dph = v[3:6]
    S, C = math.sin, math.cos
    expected = [
        U[0] / m * (C(psi) * S(th) * C(ph) + S(psi) * S(ph)) + (f_W[0] + fw[0]) / m,  # (13)
        U[0] / m * (S(psi) * S(th) * C(ph) - C(psi) * S(ph)) + (f_W[1] + fw[1]) / m,  # (14)
        U[0] / m * C(th) * C(ph) - g + (f_W[2] + fw[2]) / m,  # (15)
        (U[3] + tau_B[2]) / Izz + (Ixx - Iyy) / Izz * dph * dth,  # (18)
        (U[2] + tau_B[1]) / Iyy + (Izz - Ixx) / Iyy * dph * dpsi,  # (17)
        (U[1] + tau_B[0]) / Ixx + (Iyy - Izz) / Ixx * dth * dpsi]  # (16)
    np.testing.assert_allclose(a[:6], expected, rtol=1e-9, atol=1e-9)
    assert np.abs(tau_B).max() > 1e-3 and np.abs(f_W).max() > 1e-2  # the arm does push
