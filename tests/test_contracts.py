"""Every block against its contract (uam_core.contracts), and wrong blocks caught.

Each implementation is checked twice: its shape (``contracts.violations``: the protocol's
methods and attributes exist, the verb's parameters are named and ordered as declared) and
its behaviour through the verb (what it returns, periods in seconds, a signal of t alone
that is one). The controllers, trajectories and disturbances are taken from the registries
and the schema (``spec_groups.LAWS``, ``TRAJECTORIES`` through ``make_trajectory``, the
``scenario.*`` groups), so a new law, trajectory or disturbance is checked without editing
this file. A deliberately wrong block of each kind must fail the same checks.
"""

import numpy as np
import pytest

from conftest import CONFIG
from uam_core import contracts, params
from uam_core.clik import Clik
from uam_core.control.computed_torque import ComputedTorque
from uam_core.control.quad import QuadController
from uam_core.disturbance import Disturbance
from uam_core.model import PhysicalParams
from uam_core.plant import MultibodyPlant, PaperPlant, make_plant
from uam_core.schedule import build_plant, measure
from uam_core.signals import References
from uam_core.spec_groups import LAWS, TRAJECTORIES
from uam_core.trajectory import KINDS, make_trajectory

TC = 0.01  # [s]


def _inputs(p):
    """A measurement at t = 0.05 s and the references CLIK makes of it."""
    meas = measure(build_plant(p), 0.05)
    return meas, Clik(p, TC).step(meas).wire()


def check_shape(block, protocol):
    # what is wrong first (a missing method, a wrong signature), then the protocol check
    assert contracts.violations(block, protocol) == [], type(block).__name__
    assert isinstance(block, protocol), f'{type(block).__name__} is not a {protocol.__name__}'


def check_controller(block, meas, ref, n_out):
    """The Controller contract through its verb: a new finite array of n_out numbers."""
    check_shape(block, contracts.Controller)
    assert block.period == TC  # a period in seconds, as constructed
    u = block.step(meas, ref)
    assert isinstance(u, np.ndarray) and u.shape == (n_out,), u
    assert np.isfinite(u).all()
    assert block.step(meas, ref) is not u  # a new array each period, not a buffer
    assert isinstance(block.diagnostics(), dict)


def check_reference_generator(block, meas):
    check_shape(block, contracts.ReferenceGenerator)
    assert block.period == TC
    ref = block.step(meas)
    assert isinstance(ref, References) and ref.t == meas.t
    for part in (ref.zeta, ref.zeta_dot, ref.zeta_ddot, ref.kappa_d):
        assert np.shape(part) == (6,) and np.isfinite(part).all()


def check_signal_of_t(block, protocol, times, shape):
    """A function of t alone: the same value however often and in whatever order asked."""
    check_shape(block, protocol)
    first = [np.copy(block.sample(t)) for t in times]
    again = [np.copy(block.sample(t)) for t in reversed(times)][::-1]
    for a, b in zip(first, again):
        assert np.array_equal(a, b)
    for value in first:
        assert value.shape == shape and np.isfinite(value).all()


def check_trajectory(block):
    block.start(np.arange(6.0))
    check_shape(block, contracts.Trajectory)
    times = [0.0, 0.7, 3.2, 12.5]
    pose = [block.sample(t)[0] for t in times]
    rate = [block.sample(t)[1] for t in times]
    assert np.array_equal(pose[0], np.arange(6.0))  # starts where it was anchored
    check_signal_of_t(_Pose(block), contracts.Trajectory, times, (6,))
    check_signal_of_t(_Pose(block, 1), contracts.Trajectory, times, (6,))
    assert all(r.shape == (6,) for r in rate)


class _Pose:
    """One part (pose or rate) of a trajectory's sample, as a signal of t."""

    def __init__(self, traj, part=0):
        self.traj, self.part = traj, part

    def start(self, kappa0):
        self.traj.start(kappa0)

    def sample(self, t):
        return self.traj.sample(t)[self.part]


def check_plant(plant, twin):
    """The Plant contract: advance == set_commands, on_hold, then duration / h steps."""
    check_shape(plant, contracts.Plant)
    assert plant.h == 1e-3  # the step in seconds
    wrench = plant.hover_wrench() + np.array([0.5, 0.01, -0.02, 0.003])
    effort, force = np.array([0.02, -0.01]), np.array([0.3, 0.0, -0.1])
    seen = []
    plant.advance(wrench, effort, force, TC, lambda: seen.append(plant.wrench.copy()))
    twin.set_commands(wrench, effort, force)
    held = twin.wrench.copy()
    for _ in range(10):
        twin.step()
    assert len(seen) == 1 and np.array_equal(seen[0], held)
    assert np.array_equal(plant.x, twin.x)
    assert plant.q_full().shape == (8,) and plant.v_full().shape == (8,)
    with pytest.raises(ValueError, match='whole number'):
        plant.advance(wrench, effort, force, 0.0025)


@pytest.mark.parametrize('law', LAWS)
def test_every_controller_meets_the_controller_contract(load, law):
    p = load(controller=law)
    meas, ref = _inputs(p)
    quad = QuadController(p, TC)
    # the law asked for is the law flown (not a default of a law the kernel does not know)
    assert {quad.law} | {loop.law for loop in quad.inner.values()} == {law}
    arm = ComputedTorque(p, TC)
    assert {arm.law} | {loop.law for loop in arm.loops} == {law}
    check_controller(quad, meas, ref, 4)
    check_controller(arm, meas, ref, 2)


def test_clik_meets_the_reference_generator_contract(load):
    p = load()
    meas, _ = _inputs(p)
    check_reference_generator(Clik(p, TC), meas)


@pytest.mark.parametrize('cls', [MultibodyPlant, PaperPlant])
def test_both_plants_meet_the_plant_contract(load, cls):
    p = load()
    phys = PhysicalParams.from_params(p)
    plant, twin = cls(phys, 1e-3), cls(phys, 1e-3)
    for pl in (plant, twin):
        pl.reset(build_plant(p).q_full())
        pl.set_commands(pl.hover_wrench(), np.zeros(2), np.zeros(3))
        pl.spin_up()
    check_plant(plant, twin)
    # the schema's factory takes the step in seconds (Rates.physics_period) and keeps it
    assert make_plant(cls.kind, phys, period=1e-3).h == plant.h


@pytest.mark.parametrize('name', TRAJECTORIES)
def test_every_trajectory_meets_the_trajectory_contract(name):
    p = params.load(params.config_files(CONFIG, 'nominal', 'pid', name))
    block = make_trajectory(p)
    assert type(block) is KINDS[name][0]  # the schema's name builds that trajectory
    check_trajectory(block)


# The schema's disturbances: the scenario.* keys but the run's name, length and plant, by
# group ('scenario.wind.speed' -> wind, 'scenario.uav_force_start' -> uav_force).
NOT_DISTURBANCES = ('scenario.name', 'scenario.duration', 'scenario.plant')
# what a group needs beside its own keys to act (the schema refuses Dryden turbulence
# without a mean wind; a gust is a wind, felt through the drag)
NEEDS = {'dryden': ('wind',), 'gust': ('wind',)}
TIMES = [0.0, 1.5, 2.0, 5.0, 7.31, 12.0]  # [s]


def _disturbance_groups():
    groups = {}
    for key, spec in params.SCENARIO_SPECS.items():
        if key not in NOT_DISTURBANCES:
            name = key.split('.')[1].removesuffix('_start')
            groups.setdefault(name, {})[key] = spec
    return groups


def _on(spec):
    """A value within the spec's bounds that switches its part on: 1 (clamped)."""
    value = min(max(1.0, spec.low if spec.low is not None else 1.0),
                spec.high if spec.high is not None else 1.0)
    return value if spec.kind == 'double' else [value] * (spec.size or 4)


DISTURBANCES = _disturbance_groups()


@pytest.mark.parametrize('kind', sorted(DISTURBANCES) + ['all at once'])
def test_every_disturbance_meets_the_disturbance_contract(load, kind):
    names = sorted(DISTURBANCES) if kind == 'all at once' else [kind, *NEEDS.get(kind, ())]
    extra = {key: _on(spec) for name in names for key, spec in DISTURBANCES[name].items()}
    d = Disturbance(load(scenario='nominal', **extra))
    assert d.payload_mass >= 0.0
    check_signal_of_t(d, contracts.Disturbance, TIMES, (3,))
    # switched on: it acts on the UAV's force or its payload (else the check proves nothing)
    calm = Disturbance(load(scenario='nominal'))
    assert (d.payload_mass != calm.payload_mass
            or any(not np.array_equal(d.sample(t), calm.sample(t)) for t in TIMES)), extra


@pytest.mark.parametrize('scenario', ['nominal', 'uav_force_x', 'tip_mass'])
def test_every_scenario_file_meets_the_disturbance_contract(load, scenario):
    d = Disturbance(load(scenario=scenario))
    assert d.payload_mass >= 0.0
    check_signal_of_t(d, contracts.Disturbance, TIMES, (3,))


# -- deliberately wrong blocks: the same checks must fail --------------------------------

class SwappedController:
    """A controller that takes its arguments the other way round."""

    period = TC

    def step(self, ref, meas):
        return np.zeros(4)

    def set_params(self, p):
        pass

    def diagnostics(self):
        return {}


class BufferController(SwappedController):
    """The right signature, but it returns a list of the wrong length."""

    def step(self, meas, ref):
        return [0.0, 0.0, 0.0]


class RatePlant:
    """A plant that takes a rate and no disturbance: the verb of the old two-step API."""

    h = 1e-3
    kind = 'wrong'

    def advance(self, wrench_cmd, effort_cmd, rate):
        pass

    def q_full(self):
        return np.zeros(8)

    def v_full(self):
        return np.zeros(8)


class CallableHelix:
    """A trajectory that is only callable (helix(t)), without the contract's verb."""

    def start(self, kappa0):
        pass

    def __call__(self, t):
        return np.zeros(6), np.zeros(6)


class StatefulDisturbance:
    """A disturbance whose force depends on how often it was asked (not a function of t)."""

    payload_mass = 0.0

    def __init__(self):
        self.n = 0

    def sample(self, t):
        self.n += 1
        return np.array([float(self.n), 0.0, 0.0])


def test_a_swapped_controller_breaks_the_contract(load):
    bad = SwappedController()
    assert contracts.violations(bad, contracts.Controller) == [
        "SwappedController.step: parameters ['ref', 'meas'], not ['meas', 'ref']"]
    assert not contracts.conforms(bad, contracts.Controller)
    with pytest.raises(AssertionError):
        check_controller(bad, *_inputs(load()), 4)


def test_a_controller_of_the_right_shape_but_wrong_output_fails_the_check(load):
    bad = BufferController()
    assert contracts.conforms(bad, contracts.Controller)  # the shape alone passes
    with pytest.raises(AssertionError):
        check_controller(bad, *_inputs(load()), 4)


def test_a_plant_with_the_wrong_verb_breaks_the_contract():
    found = contracts.violations(RatePlant(), contracts.Plant)
    assert found and all(v.startswith('RatePlant.advance') for v in found), found
    with pytest.raises(AssertionError):
        check_shape(RatePlant(), contracts.Plant)


def test_a_trajectory_without_sample_breaks_the_contract():
    assert contracts.violations(CallableHelix(), contracts.Trajectory) == [
        'CallableHelix: no method sample()']
    with pytest.raises(AssertionError):
        check_trajectory(CallableHelix())


def test_a_disturbance_with_state_fails_the_signal_check():
    assert contracts.conforms(StatefulDisturbance(), contracts.Disturbance)
    with pytest.raises(AssertionError):
        check_signal_of_t(StatefulDisturbance(), contracts.Disturbance, [0.0, 1.0], (3,))


def test_a_missing_attribute_breaks_the_contract():
    bare = type('Bare', (), {'step': lambda self, meas, ref: np.zeros(4),
                             'set_params': lambda self, p: None,
                             'diagnostics': lambda self: {}})()
    assert contracts.violations(bare, contracts.Controller) == ["Bare: no attribute 'period'"]
    assert not isinstance(bare, contracts.Controller)


def test_a_law_registered_only_in_the_schema_is_refused_in_one_line():
    """A law the schema knows but the control code does not: ParamError naming where."""
    from uam_core import params as params_mod
    from uam_core.control.gains import LoopParams
    from uam_core.control.quad import InnerLoop
    p = params_mod.load(list(params_mod.config_files(CONFIG, 'nominal', 'pid')))
    with pytest.raises(params_mod.ParamError, match='demo_law: no gains for it in '
                       'uam_core.control.gains.LoopParams.from_params'):
        LoopParams.from_params(p, 'demo_law', 'z')
    pid = LoopParams.from_params(p, 'pid', 'z')
    with pytest.raises(params_mod.ParamError, match=r'demo_law: no code in '
                       r'uam_core.control.quad._LAW_CODE'):
        InnerLoop(LoopParams('demo_law', pid=pid.pid), 'z', TC)
