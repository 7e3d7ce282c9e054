"""Tests of a payload picked up in flight (issue 9, item 4).

A payload picked up in flight (issue 9, item 4): the tip mass appears at
scenario.tip_weight_start, at rest, so the plant keeps its momentum and its velocity jumps;
the run is the payload-free one up to that tick and the tip_mass one's model after it.
(Batch == graph with a pickup: tests/test_disturbance.py.)
"""

import numpy as np
import pinocchio as pin
import pytest

from uam_core.disturbance import Disturbance
from uam_core.plant import make_plant
from uam_core.model import PhysicalParams, UamModel
from uam_core.schedule import Simulation, build_plant


def _momentum_about_origin(model: UamModel, q, v):
    """(linear [kg m/s], angular about the world origin [kg m^2/s]) of the whole tree."""
    d = model.data()
    hg = pin.computeCentroidalMomentum(model.pin, d, q, v)  # about the centre of mass
    c = d.com[0]
    return hg.linear.copy(), hg.angular + np.cross(c, hg.linear)


def _kinetic_energy(model: UamModel, q, v):
    return pin.computeKineticEnergy(model.pin, model.data(), q, v)


@pytest.mark.parametrize('kind', ['multibody', 'paper'])
def test_pickup_at_rest_keeps_the_momentum_and_loses_energy(load, kind):
    p = load('tip_mass', **{'scenario.tip_weight': 2.0, 'scenario.tip_weight_start': 1.0,
                            'scenario.plant': kind})
    dist = Disturbance(p)
    assert dist.payload_at(0.999) == 0.0 and dist.payload_at(1.0) == 2.0 / p['gravity']
    plant = build_plant(p)
    assert plant.model.payload_mass == 0.0
    m0 = plant.model.total_mass
    q = np.array([0.3, -0.2, 1.0, 0.4, 0.1, -0.15, 0.5, -0.3])
    v = np.array([0.8, -0.5, 0.3, 0.6, -0.4, 0.7, 1.5, -2.0])
    plant.reset(q, v)
    old = plant.model
    plant.carry(dist.payload_at(1.0))
    new = plant.model
    assert new.payload_mass == pytest.approx(2.0 / p['gravity'], rel=1e-15)
    assert new.total_mass == pytest.approx(m0 + new.payload_mass, rel=1e-14)
    assert np.array_equal(plant.x[:8], q)  # the position does not jump
    v_after = plant.x[8:]
    assert not np.allclose(v_after, v)  # the velocity does
    lin0, ang0 = _momentum_about_origin(old, q, v)
    lin1, ang1 = _momentum_about_origin(new, q, v_after)
    assert np.allclose(lin1, lin0, rtol=0, atol=1e-12)  # the payload held 0 before
    assert np.allclose(ang1, ang0, rtol=0, atol=1e-12)
    # the centre of mass slows by m_old / m_new
    d0, d1 = old.data(), new.data()
    pin.centerOfMass(old.pin, d0, q, v)
    pin.centerOfMass(new.pin, d1, q, v_after)
    assert np.allclose(d1.vcom[0], d0.vcom[0] * m0 / new.total_mass, rtol=0, atol=1e-12)
    e0, e1 = _kinetic_energy(old, q, v), _kinetic_energy(new, q, v_after)
    assert 0.0 < e1 < e0  # a perfectly inelastic impact
    # asked again with the same mass: nothing; a dropped payload keeps the velocity
    x = plant.x.copy()
    plant.carry(dist.payload_at(5.0))
    assert np.array_equal(plant.x, x) and plant.model is new
    plant.carry(0.0)
    assert np.array_equal(plant.x, x) and plant.model.payload_mass == 0.0


def test_carried_plant_integrates_the_payload_model():
    phys = PhysicalParams.from_params(_params())
    a = make_plant('multibody', phys, period=1e-3, payload_mass=0.2)
    b = make_plant('multibody', phys, period=1e-3)
    b.carry(0.2)  # at rest: no jump
    for plant in (a, b):
        plant.reset(np.zeros(8))
        plant.set_commands(plant.hover_wrench(), np.array([0.05, -0.02]), np.zeros(3))
        plant.spin_up()
        for _ in range(200):
            plant.step()
    assert np.array_equal(a.x, b.x)


def _params():
    from uam_core import params
    from conftest import CONFIG
    return params.load(params.config_files(CONFIG, 'nominal', 'stwca'))


def test_run_with_a_pickup_is_nominal_until_it_then_carries_the_payload(load):
    p_nom = load('nominal')
    p_pick = load('nominal', **{'scenario.tip_weight': 1.3, 'scenario.tip_weight_start': 0.5})
    p_tip = load('tip_mass')
    runs = {}
    for name, p in (('nominal', p_nom), ('pickup', p_pick), ('tip', p_tip)):
        sim = Simulation(p)
        for _ in range(1000):
            sim.tick()
        runs[name] = (sim, sim.trace.arrays())
    nom, pick = runs['nominal'][1], runs['pickup'][1]
    k = 500  # the tick at t = 0.5 s: measured before the pickup
    assert np.array_equal(pick['q'][:k + 1], nom['q'][:k + 1])
    assert np.array_equal(pick['v'][:k + 1], nom['v'][:k + 1])
    # from the next tick on the vehicle carries 0.1325 kg more: the velocity jumped and the
    # weight pulls it down against the nominal run's
    assert not np.array_equal(pick['v'][k + 1], nom['v'][k + 1])
    assert pick['q'][-1, 2] < nom['q'][-1, 2] - 1e-4
    sim_pick, sim_tip = runs['pickup'][0], runs['tip'][0]
    assert sim_pick.plant.model.payload_mass == sim_tip.plant.model.payload_mass
    assert sim_pick.plant.model.total_mass == sim_tip.plant.model.total_mass
    # tip_weight_start 0 is the tip_mass scenario as before, hovering with its payload; a
    # later pickup starts from the payload-free hover
    g = p_tip['gravity']
    assert build_plant(p_tip).wrench[0] == pytest.approx(
        sim_tip.plant.model.total_mass * g, rel=1e-9)
    assert build_plant(p_pick).wrench[0] == pytest.approx(
        build_plant(p_nom).model.total_mass * g, rel=1e-9)
