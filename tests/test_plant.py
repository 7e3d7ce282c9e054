"""Plants: conservation laws, paper plant against multibody plant, mixer, hover."""

import numpy as np
import pinocchio as pin
import pytest

from uam_core.model import PhysicalParams
from uam_core.plant import Mixer, MultibodyPlant, PaperPlant, make_plant
from uam_core.schedule import Simulation


def _phys(p, gravity=None):
    if gravity is not None:
        p = dict(p, gravity=gravity)
    return PhysicalParams.from_params(p)


def _momentum(plant):
    """Linear momentum and angular momentum about the world origin."""
    m, d = plant.model.pin, plant.model.data()
    q, v = plant.x[:plant.n], plant.x[plant.n:]
    hg = pin.computeCentroidalMomentum(m, d, q, v)
    com = d.com[0]
    return hg.linear.copy(), hg.angular + np.cross(com, hg.linear)


def test_multibody_conserves_momentum_in_zero_gravity_with_the_arm_moving(load):
    plant = make_plant('multibody', _phys(load(), gravity=0.0), period=1e-3)
    q0 = np.array([0.0, 0.0, 1.0, 0.2, 0.1, -0.1, 0.3, -0.2])
    v0 = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2, 0.5, -0.4])
    plant.reset(q0, v0)
    L0, H0 = _momentum(plant)
    for k in range(2000):  # 2 s of internal joint torques, no thrust
        plant.set_commands(np.zeros(4), [0.05 * np.sin(3e-3 * k), -0.04 * np.cos(5e-3 * k)])
        plant.step()
    L1, H1 = _momentum(plant)
    assert np.abs(plant.x[6:8] - q0[6:8]).max() > 0.1  # the arm did move
    np.testing.assert_allclose(L1, L0, atol=1e-10)
    np.testing.assert_allclose(H1, H0, atol=1e-10)


def test_multibody_conserves_energy_without_inputs(load):
    plant = make_plant('multibody', _phys(load()), period=1e-3)
    plant.reset(np.array([0, 0, 1.0, 0.1, 0.2, -0.3, 0.8, -0.6]),
                np.array([0.2, 0.1, 0.3, 0.4, -0.5, 0.3, 1.0, 2.0]))
    plant.set_commands(np.zeros(4), np.zeros(2))
    m, d = plant.model.pin, plant.model.data()

    def energy():
        q, v = plant.x[:8], plant.x[8:]
        return pin.computeKineticEnergy(m, d, q, v) + pin.computePotentialEnergy(m, d, q)

    e0 = energy()
    for _ in range(2000):
        plant.step()
    assert abs(energy() - e0) < 1e-8 * max(1.0, abs(e0))


@pytest.mark.parametrize('lock', [True, False])
def test_paper_plant_matches_multibody_plant(load, lock):
    """The paper plant against the rigid-body one: arm locked, agree; arm free and slow, close.

    Arm locked: both are one rigid body (the paper's UAV equations use Euler rates for
    body rates, so they agree to second order in the angles). Arm free and slow: close.
    The gyroscopic terms, which vanish here to first order, are pinned where the two models
    differ by them: test_equations_plant (eqs. 4-6, 16-18 at random rates with unequal
    inertias, and the exact coupling where the models coincide).
    """
    p = load()
    out = {}
    for kind, cls in (('multibody', MultibodyPlant), ('paper', PaperPlant)):
        plant = make_plant(kind, _phys(p), period=1e-3, lock_arm=lock)
        assert type(plant) is cls and plant.kind == kind  # not one plant compared with itself
        q0 = np.zeros(plant.n)
        q0[2] = 1.0
        plant.reset(q0)
        x0 = plant.x.copy()
        U = plant.hover_wrench() + np.array([0.1, 0.005, -0.004, 0.01])
        plant.set_commands(U, [0.002, -0.002])
        for _ in range(1000):
            plant.step()
        out[kind] = plant.x.copy()
    # the comparison means something only if both the UAV's position and attitude (and the
    # free arm) moved by much more than the tolerance
    tol = 5e-5 if lock else 1e-4
    moved = np.abs(out['multibody'] - x0)
    assert moved[:3].max() > 100 * tol and moved[3:6].max() > 10 * tol
    if not lock:
        assert moved[6:8].max() > 10 * tol
    np.testing.assert_allclose(out['paper'], out['multibody'], atol=tol)
    assert np.abs(out['paper'] - out['multibody']).max() > 0.0  # two models, not one


def test_mixer_round_trip_and_limits(load):
    uav = _phys(load()).uav
    mix = Mixer(uav)
    U = np.array([21.6, 0.3, -0.2, 0.05])
    np.testing.assert_allclose(mix.wrench(mix.rotor_speeds(U)), U, rtol=1e-12, atol=1e-12)
    speeds = mix.rotor_speeds(np.array([1e4, 0.0, 0.0, 0.0]))
    assert np.all(speeds == uav.rotor_speed_max)
    # yaw is given up first: roll survives a yaw demand beyond what the rotors can give
    out = mix.wrench(mix.rotor_speeds(np.array([21.6, 0.5, 0.0, -5.0])))
    assert out[1] == pytest.approx(0.5) and out[0] == pytest.approx(21.6) and -5.0 < out[3] < 0
    # a roll/pitch demand beyond reach is scaled, keeping its direction and the thrust
    U = np.array([21.6, 40.0, -30.0, 0.1])
    out = mix.wrench(mix.rotor_speeds(U))
    assert out[0] == pytest.approx(21.6, rel=1e-12)
    assert 0.0 < out[1] < 40.0 and out[2] / out[1] == pytest.approx(-0.75, rel=1e-9)
    assert out[3] == pytest.approx(0.1, rel=1e-9)  # rotors 1 and 3 still have room for it
    assert np.all(mix.rotor_speeds(U) <= uav.rotor_speed_max)
    # no thrust asked with a large roll torque: no thrust given (clipping single rotors
    # would have made it half the maximum)
    out = mix.wrench(mix.rotor_speeds(np.array([-3.0, 50.0, 0.0, 0.0])))
    np.testing.assert_allclose(out, 0.0, atol=1e-12)
    # anything the rotors can give is given exactly, also when yaw is what brings a rotor
    # into range (the review's example)
    rng = np.random.default_rng(7)
    lo, hi = uav.rotor_speed_min ** 2, uav.rotor_speed_max ** 2
    wrenches = [np.array([29.13, -0.548, 6.378, -0.596])]
    wrenches += [mix.A @ rng.uniform(lo, hi, 4) for _ in range(2000)]
    for U in wrenches:
        np.testing.assert_allclose(mix.wrench(mix.rotor_speeds(U)), U, rtol=1e-9, atol=1e-9)


def test_failsafe_hover_thrust_does_not_know_the_payload(load):
    p = load(scenario='tip_mass')
    plant = make_plant('multibody', _phys(p), period=1e-3, payload_mass=0.5)
    links = p['uav.mass'] + 2.0 * p['arm.link_mass']
    assert plant.nominal_hover_wrench()[0] == pytest.approx(links * p['gravity'], rel=1e-12)
    assert plant.hover_wrench()[0] == pytest.approx((links + 0.5) * p['gravity'], rel=1e-12)


def _hovering(load, controller):
    """A simulation asked to hold the initial hover (helix of zero size), and that pose."""
    p = load(controller=controller, **{'helix.radius': 0.0, 'helix.climb_rate': 0.0,
                                       'helix.roll_amplitude': 0.0, 'helix.pitch_amplitude': 0.0,
                                       'helix.yaw_amplitude': 0.0})
    hover = np.array([*p['initial.position'], p['initial.yaw'], 0.0, 0.0, 0.0, 0.0])
    return Simulation(p), hover


@pytest.mark.parametrize('controller', ['stwca', 'pid'])
def test_hover_holds(load, controller):
    sim, hover = _hovering(load, controller)
    sim.plant.x[8 + 2] = sim.plant.x[8 + 5] = sim.plant.x[8 + 6] = 0.1  # kick: vz, roll, q1 rates
    sim.run(0.5)
    assert np.abs(sim.plant.x[:8] - hover).max() > 5e-4  # the kick did move it
    sim.run(4.5)
    assert np.abs(sim.plant.x[:8] - hover).max() < 1e-3  # and it came back


@pytest.mark.parametrize('controller', ['stwca', 'pid'])
def test_hover_recovers_from_a_kick_that_saturates_the_rotors(load, controller):
    # Roll rate, climb rate and joint rate at once: the roll demand is beyond what the
    # rotors give while the altitude loop cuts the thrust. (A mixer that clipped single
    # rotors turned that into half the maximum thrust and STWCA flew away.)
    sim, hover = _hovering(load, controller)
    sim.plant.x[8 + 2], sim.plant.x[8 + 5], sim.plant.x[8 + 6] = 0.3, 0.3, 0.5
    sim.run(0.1)
    a = sim.trace.arrays()
    assert np.abs(a['wrench'] - a['wrench_cmd']).max() > 1.0  # it did saturate
    sim.run(4.9)
    # back inside the STWCA band |sigma_z| <= epsilon_z, i.e. |e_z| <= 0.1 / 10 m
    assert np.abs(sim.plant.x[:8] - hover).max() < 0.02
