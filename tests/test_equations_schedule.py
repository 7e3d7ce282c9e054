"""Tests of batch mode's bookkeeping around the equations (trace, limits, metrics).

Batch mode's bookkeeping around the equations: the trace and what it records at t_k,
run()'s limits, progress and stop, the metrics of a run, and live parameter changes of
every block (the nodes' on-set callbacks call these set_params).
"""

import math

import numpy as np
import pytest

from uam_core import params as params_mod
from uam_core.clik import Clik
from uam_core.control.computed_torque import ComputedTorque
from uam_core.control.quad import QuadController
from uam_core.kinematics import Kinematics, rot_zyx
from uam_core.metrics import summary, tracking_errors
from uam_core.model import PhysicalParams, UamModel
from uam_core.schedule import BadCommand, Simulation, Trace, measure, run_result
from uam_core.signals import encode_state


def test_trace_grows_and_keeps_every_row():
    tr = Trace(capacity=2)
    for k in range(9):
        tr.append(t=0.1 * k, q=np.full(8, k), gains=np.arange(12) + k)
        assert tr.last('t') == pytest.approx(0.1 * k) and tr.n == k + 1
    a = tr.arrays()
    assert a['q'].shape == (9, 8) and a['ee_rot'].shape == (9, 3, 3)
    np.testing.assert_array_equal(a['q'][:, 0], np.arange(9))
    np.testing.assert_array_equal(a['gains'][-1], np.arange(12) + 8)
    tr.reserve(4)  # smaller than held: nothing lost
    assert len(tr.arrays()['t']) == 9 and Trace().n == 0


def test_a_whole_row_is_the_row_of_every_column_named():
    """append_all (the batch loop's) writes what append with every column named writes.

    Each column gets its own value (a value in the wrong column, or a row that the
    doubling of the buffer loses, would differ), across the growth of the buffer.
    """
    rng = np.random.default_rng(3)
    named, whole = Trace(capacity=2), Trace(capacity=3)
    for _ in range(7):
        row = {k: rng.standard_normal(shape) for k, shape in Trace.COLUMNS.items()}
        row['t'] = float(rng.standard_normal())
        named.append(**row)
        whole.append_all(*row.values())
        assert whole.n == named.n
    a, b = named.arrays(), whole.arrays()
    assert list(Trace.COLUMNS) == list(a) == list(b)
    for k in Trace.COLUMNS:
        np.testing.assert_array_equal(b[k], a[k], err_msg=k)
    assert len({float(b[k].ravel()[0]) for k in b}) == len(b)  # no two columns alike


@pytest.mark.parametrize('law', ['stwca', 'implicit_stw', 'pid'])
def test_the_trace_records_the_state_and_commands_of_each_tick(load, law):
    p = load(controller=law)
    sim = Simulation(p)
    seen = []
    sim.listeners.append(lambda *args: seen.append(args))
    res = sim.run(0.005)
    a = sim.trace.arrays()
    kin = Kinematics(UamModel(PhysicalParams.from_params(p)))
    assert len(seen) == 5 and res['steps'] == 5 and res['sim_time'] == pytest.approx(0.005)
    for k, (s, t, odom, joints, ref, wrench, effort) in enumerate(seen):
        assert s is sim and t == a['t'][k] == k * sim.tc
        np.testing.assert_array_equal(wrench, a['wrench_cmd'][k])
        np.testing.assert_array_equal(effort, a['effort'][k])
        np.testing.assert_array_equal(ref.zeta, a['zeta_r'][k])
        np.testing.assert_array_equal(ref.kappa_d, a['kappa_d'][k])
        assert odom.position == tuple(a['q'][k][:3]) and joints.position == tuple(a['q'][k][6:])
        # the joint efforts in the message: those applied since the previous tick
        assert joints.effort == (tuple(a['effort'][k - 1]) if k else (0.0, 0.0))
        np.testing.assert_allclose(a['v'][k][:3], rot_zyx(*a['q'][k][[5, 4, 3]]) @ odom.linear,
                                   atol=1e-15)
        p_ee, R_ee = kin.ee_pose(a['q'][k])
        np.testing.assert_array_equal(a['ee_pos'][k], p_ee)
        np.testing.assert_array_equal(a['ee_rot'][k], R_ee)
        np.testing.assert_allclose(sim.plant.mixer.wrench(a['rotor_speeds'][k]), a['wrench'][k],
                                   rtol=1e-12, atol=1e-12)
    loops = (*sim.quad.inner.values(), *sim.arm.loops)
    if law in ('stwca', 'implicit_stw'):  # both adapt K1, K2: the trace records them
        np.testing.assert_array_equal(a['gains'][-1],
                                      [g for lp in loops for g in (lp.stw.k1, lp.stw.k2)])
        assert np.all(a['gains'][-1] != 0.0)
    else:
        np.testing.assert_array_equal(a['gains'], 0.0)
    # the measurement carries the applied joint efforts of the previous tick
    odom, joints = encode_state(sim.plant.q_full(), sim.plant.v_full(), sim.plant.effort)
    assert joints.effort == tuple(sim.plant.effort)
    m = measure(sim.plant, 0.5)
    assert m.t == 0.5 and m.q8() == pytest.approx(sim.plant.q_full())


def test_run_limits_progress_stop_and_result(load):
    p = load()
    sim = Simulation(p)
    with pytest.raises(params_mod.ParamError,
                       match=r'duration 0.0001 s: shorter than one control period \(0.001 s\)'):
        sim.run(1e-4)
    with pytest.raises(params_mod.ParamError, match='shorter than one control period'):
        sim.run(math.nan)
    with pytest.raises(params_mod.ParamError, match='more than 1e10 control periods'):
        sim.run(1e8)
    sim.run(0.001)  # exactly one period is allowed
    assert sim.k == 1
    calls = []
    sim.run(0.1, progress=lambda *a: calls.append(a))
    assert len(calls) == 50  # every 2 ticks of 100
    t, duration, wall = calls[-1]
    assert t == pytest.approx(0.1) and duration == 0.1 and 0.0 < wall < 60.0
    assert [c[0] for c in calls] == pytest.approx([0.002 * (i + 1) for i in range(50)])  # k even
    few = []
    Simulation(p).run(0.01, progress=lambda *a: few.append(a))
    assert [c[0] for c in few] == pytest.approx([0.001 * (i + 1) for i in range(10)])
    odd = []
    Simulation(p).run(0.125, progress=lambda *a: odd.append(a))
    assert len(odd) == 62  # every 125 // 50 = 2 ticks
    whole = Simulation(dict(p, **{'scenario.duration': 0.003}))
    assert whole.run()['steps'] == 3  # no duration: the scenario's
    stopper = Simulation(p)
    stopper.listeners.append(lambda s, *a: setattr(s, 'stop_requested', s.k >= 2))
    res = stopper.run(1.0)
    assert stopper.k == 3 and res['sim_time'] == pytest.approx(0.003) and res['steps'] == 3
    assert (res['scenario'], res['controller'], res['plant']) == ('nominal', 'stwca', 'multibody')
    assert 0.0 < res['wall_time'] < 60.0
    assert res['steps_per_second'] == pytest.approx(3 / res['wall_time'])
    assert res['real_time_factor'] == pytest.approx(0.003 / res['wall_time'])
    with pytest.raises(params_mod.ParamError, match='does not divide'):
        Simulation(dict(p, **{'rates.control': 300.0}))


def test_run_result_is_the_metrics_of_the_trace(load):
    p = load(scenario='tip_mass', controller='pid')
    rng = np.random.default_rng(4)
    n = 40
    kd = rng.normal(size=(n, 6))
    pos = rng.normal(size=(n, 3))
    rot = np.array([rot_zyx(*rng.normal(size=3)) for _ in range(n)])
    w, e = rng.normal(size=(n, 4)), rng.normal(size=(n, 2))
    out, e_pos, e_rot = run_result(p, kd, pos, rot, w, e, 2.0, 4000, 0.5)
    ep, er = tracking_errors(kd[:, :3], kd[:, 3:6], pos, rot)
    np.testing.assert_array_equal(e_pos, ep)
    np.testing.assert_array_equal(e_rot, er)
    ref = summary(ep, er, np.hstack((w, e)))
    for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max', 'variation'):
        assert out[key] == ref[key]
    assert (out['scenario'], out['controller'], out['plant']) == ('tip_mass', 'pid', 'multibody')
    assert (out['sim_time'], out['wall_time'], out['steps']) == (2.0, 0.5, 4000)
    assert out['steps_per_second'] == 8000.0 and out['real_time_factor'] == 4.0
    zero, _, _ = run_result(p, kd[:0], pos[:0], rot[:0], w[:0], e[:0], 0.0, 0, 0.0)
    assert zero['steps_per_second'] == 0.0 and zero['real_time_factor'] == 0.0
    assert zero['variation'] == dict.fromkeys(('U1', 'U2', 'U3', 'U4', 'tau1', 'tau2'), 0.0)


def test_a_non_finite_command_stops_the_run(load):
    sim = Simulation(load())
    sim.quad.step = lambda meas, ref: np.array([math.inf, 0.0, 0.0, 0.0])
    sim.arm.step = lambda meas, ref: np.array([-math.inf, 0.0])
    with pytest.raises(BadCommand, match=r't=0.0000s: non-finite command'):
        sim.tick()


@pytest.mark.parametrize('law', ['stwca', 'pid'])
def test_live_parameter_changes_take_effect_and_keep_the_state(load, law):
    p = load(controller=law)
    h = 1.0 / p['rates.control']
    sim = Simulation(p)
    sim.run(0.05)
    quad, arm, clik = sim.quad, sim.arm, sim.clik
    integrals = [quad.outer[a].integral for a in 'xy']
    before = {lp: dict(blk.diagnostics()) for lp, blk in quad.inner.items()}
    new = dict(p)
    new['control.outer.x.kp'] = 9.0
    new['control.attitude_reference_filter'] = 0.04
    new['clik.gain'] = (1.0,) * 6
    new['clik.damping'] = 0.5
    new['clik.acceleration_filter'] = 0.05
    loops = ('z', 'roll', 'pitch', 'yaw', 'q1', 'q2')
    for lp in loops:
        if law == 'stwca':
            new[f'control.stwca.{lp}.lambda'] = 3.0
            new[f'control.stwca.{lp}.tau'] = 0.03
            new[f'control.stwca.{lp}.alpha'] = 7.0
        else:
            new[f'control.pid.{lp}.kp'] = 11.0
    if law == 'stwca':
        new['control.stwca.gain_floor'] = 0.5
        new['control.stwca.gain_ceiling'] = 50.0
    quad.set_params(new)
    arm.set_params(new)
    clik.set_params(new)
    assert quad.outer['x'].kp == 9.0 and quad.outer['y'].kp == p['control.outer.y.kp']
    assert [quad.outer[a].integral for a in 'xy'] == integrals  # integrators kept
    c = 1.0 - math.exp(-h / 0.04)
    for d in (*quad._d1.values(), *quad._d2.values()):
        assert d._a == pytest.approx(c)
    assert np.array_equal(clik.K, np.ones(6)) and clik.mu2 == pytest.approx(0.25)
    assert clik._dd._a == pytest.approx(1.0 - math.exp(-h / 0.05))
    for blk in (*quad.inner.values(), *arm.loops):
        if law == 'stwca':
            assert blk.stw.gains.lam == 3.0 and blk.stw.gains.alpha == 7.0
            assert blk.stw._diff._a == pytest.approx(1.0 - math.exp(-h / 0.03))
            assert (blk.stw.floor, blk.stw.ceiling) == (0.5, 50.0)
        else:
            assert blk.pid.kp == 11.0
    for lp, blk in quad.inner.items():  # adapted gains and integrals kept
        if law == 'stwca':
            assert blk.stw.k1 == before[lp]['k1'] and blk.stw.k2 == before[lp]['k2']
        else:
            assert blk.pid.integral == before[lp]['integral']
    sim.run(0.01)  # and it still runs
    if law == 'stwca':
        assert all(blk.stw.k1 >= 0.5 for blk in quad.inner.values())
    d = quad.diagnostics()
    assert set(d) == {'z', 'roll', 'pitch', 'yaw', 'phi_d', 'theta_d'}
    assert d['phi_d'] == quad.phi_d and d['theta_d'] == quad.theta_d
    assert set(arm.diagnostics()) == {'q1', 'q2'}


def test_blocks_built_alone_start_from_their_parameters(load):
    p = load()
    h = 1.0 / p['rates.control']
    quad = QuadController(p, h)
    assert quad.mass == pytest.approx(p['uav.mass'] + 2 * p['arm.link_mass'])
    assert (quad.Ixx, quad.Iyy, quad.Izz) == p['uav.inertia'] and quad.g == p['gravity']
    assert quad.phi_d == 0.0 and quad.theta_d == 0.0
    for lp, blk in quad.inner.items():
        g = blk.stw.gains
        k = f'control.stwca.{lp}.'
        assert (g.lam, g.k1_0, g.k2_0, g.alpha, g.epsilon, g.tau) == tuple(
            p[k + n] for n in ('lambda', 'k1_0', 'k2_0', 'alpha', 'epsilon', 'tau'))
        assert blk.diagnostics() == {'sigma': 0.0, 'k1': g.k1_0, 'k2': g.k2_0}
    arm = ComputedTorque(p, h)
    assert arm.model.payload_mass == 0.0 and arm.law == 'stwca'
    pid = QuadController(load(controller='pid'), h)
    assert pid.inner['z'].diagnostics() == {'error_rate': 0.0, 'integral': 0.0}
    assert not pid.model_based and quad.model_based
    clik = Clik(p, h)
    assert clik.zeta_r is None and np.array_equal(clik.error, np.zeros(6))


def test_initial_state_and_plant_from_the_scenario(load):
    from uam_core.schedule import build_plant, initial_state
    p = load(scenario='tip_mass', **{'initial.yaw': 0.7, 'initial.position': (1.0, -2.0, 3.0)})
    np.testing.assert_array_equal(initial_state(p), [1.0, -2.0, 3.0, 0.7, 0, 0, 0, 0])
    plant = build_plant(p)
    np.testing.assert_array_equal(plant.q_full(), initial_state(p))
    assert plant.model.payload_mass == pytest.approx(1.3 / p['gravity'], rel=1e-12)
    np.testing.assert_array_equal(plant.force_world, np.zeros(3))
    np.testing.assert_array_equal(plant.effort, np.zeros(2))
    np.testing.assert_allclose(plant.wrench, plant.hover_wrench(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.f(plant.x), 0.0, atol=1e-12)  # at rest, payload and all
