"""The compiled kernels (uam_core.kernels, issue 9 item 6) against the readable Python.

* RK4: the compiled bookkeeping is the reference Plant.step, bit for bit;
* CLIK: the kernel agrees with the matrix form Clik._rate (numpy, LAPACK) to 1e-12 at
  many configurations; compiled, it is its own Python source run by CPython bit for bit
  over a whole run (the explicit STWCA amplifies any last-bit difference, so a whole run
  can only agree to 1e-12 by agreeing exactly; see uam_core/kernels/clik_fast.py);
* the controllers (kernels/loops_fast.py) and the mixer's rotor speeds
  (kernels/mixer_fast.py): the compiled blocks are the readable classes of
  uam_core.control and uam_core.plant.Mixer, bit for bit, tick by tick at random states
  with every option of the laws, and over whole runs of the three laws in the nominal and
  the disturbed scenarios;
* UAM_KERNELS=0 runs the reference.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from uam_core import kernels
from uam_core.clik import Clik
from uam_core.control.computed_torque import ComputedTorque
from uam_core.control.quad import QuadController
from uam_core.kernels import clik_fast, loops_fast, mixer_fast, rk4_fast
from uam_core.physical import PhysicalParams
from uam_core.plant import Mixer
from uam_core.schedule import Simulation, build_plant
from uam_core.signals import Measurement, References

from uam_core.control.gains import STW_LAWS  # noqa: E402
from uam_core.spec_groups import LAWS  # noqa: E402 - every law, a new one checked by itself


def test_kernels_are_on_and_compiled(load):
    # numba is pinned (requirements.txt): the kernels run, not their Python fallback
    assert kernels.ENABLED
    assert hasattr(rk4_fast.stage, 'py_func') and hasattr(clik_fast.clik_rate, 'py_func')
    p = load()
    QuadController(p, 0.001), ComputedTorque(p, 0.001), build_plant(p)
    for fn in (loops_fast.quad_step, loops_fast.joint_loops, mixer_fast.rotor_speeds):
        assert hasattr(fn, 'py_func') and fn.signatures, fn  # compiled when blocks are built


@pytest.mark.parametrize('kind,lag', [('multibody', 0.0), ('multibody', 0.02)])
def test_rk4_kernel_is_the_reference_step_bit_for_bit(load, monkeypatch, kind, lag):
    p = load(**{'scenario.plant': kind, 'uav.motor_time_constant': lag})
    plants = []
    for on in (False, True):
        monkeypatch.setattr(kernels, 'ENABLED', on)
        plant = build_plant(p)
        assert (plant._rk4 is not None) == on
        plant.reset(np.array([0.3, -0.2, 1.0, 0.4, 0.1, -0.15, 0.5, -0.3]),
                    np.array([0.8, -0.5, 0.3, 0.6, -0.4, 0.7, 1.5, -2.0]))
        plants.append(plant)
    rng = np.random.default_rng(4)
    for i in range(300):
        wrench = plants[0].hover_wrench() + rng.normal(0.0, [2.0, 0.05, 0.05, 0.02])
        effort, force = rng.normal(0.0, 0.1, 2), rng.normal(0.0, 0.5, 3)
        for plant in plants:
            plant.set_commands(wrench, effort, force)
            for _ in range(3):
                plant.step()
        assert np.array_equal(plants[0].x, plants[1].x), i


def test_rk4_kernel_reports_divergence(load):
    from uam_core.plant import PlantDiverged
    plant = build_plant(load())
    assert plant._rk4 is not None
    plant.x[8] = np.inf
    with pytest.raises(PlantDiverged, match='no longer finite'):
        plant.step()


def test_clik_kernel_agrees_with_the_matrix_form_to_1e12(load):
    p = load()
    clik = Clik(p, 0.001)
    assert clik._fast is not None
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(300):
        q8 = rng.uniform(-1.0, 1.0, 8)
        q8[4:6] *= 0.6  # theta, phi away from +-pi/2
        kd, kd_dot = rng.uniform(-1.0, 1.0, 6), rng.uniform(-1.0, 1.0, 6)
        K = rng.uniform(0.0, 50.0, 6)
        mu2 = rng.uniform(1e-4, 0.1)
        rates = rng.uniform(-2.0, 2.0, 2)
        clik._damp = mu2 * np.eye(6)
        e_ref, zd_ref = clik._rate(q8, kd, kd_dot, K, mu2, rates)
        e, zd = clik._fast(q8, kd, kd_dot, K, mu2, rates)
        assert np.allclose(e, e_ref, rtol=0, atol=1e-12)
        scale = max(1.0, float(np.abs(zd_ref).max()))
        worst = max(worst, float(np.abs(zd - zd_ref).max()) / scale)
    assert worst < 1e-12, worst


def test_clik_kernel_refuses_a_singular_system_as_the_reference(load):
    clik = Clik(load(), 0.001)
    # a "damping" that makes J J^T + mu^2 I indefinite: the factorisation stops at a pivot
    q8 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.3, 0.0])
    J_args = (q8, np.ones(6), np.zeros(6), np.ones(6), -1e3, np.zeros(2))
    with pytest.raises(np.linalg.LinAlgError, match=r'damped least squares failed \(info 1\)'):
        clik._fast(*J_args)
    clik._damp = -1e3 * np.eye(6)
    with pytest.raises(np.linalg.LinAlgError, match='damped least squares failed'):
        clik._rate(*J_args)


def test_whole_run_compiled_is_the_python_source_bit_for_bit(load, monkeypatch):
    """A whole 10 s STWCA helix run: compiled kernels equal the same functions in CPython.

    The nominal helix with STWCA (the law most sensitive to a last bit), a whole 10 s
    run: the compiled kernels against the same functions run by CPython.
    """
    p = load()
    runs = []
    for compiled in (True, False):
        if not compiled:
            for mod, name in ((clik_fast, 'clik_rate'), (rk4_fast, 'stage'),
                              (rk4_fast, 'finish')):
                monkeypatch.setattr(mod, name, getattr(mod, name).py_func)
        sim = Simulation(p)
        sim.run(10.0)
        runs.append(sim.trace.arrays())
    for name, a in runs[0].items():
        assert np.abs(a - runs[1][name]).max(initial=0.0) <= 1e-12, name
        assert np.array_equal(a, runs[1][name]), name


def test_uam_kernels_0_runs_the_reference():
    code = ('from uam_core import kernels; from uam_core.clik import Clik; '
            'from uam_core import params; from pathlib import Path; '
            'p = params.load(params.config_files(Path("config"), "nominal", "stwca")); '
            'from uam_core.schedule import build_plant; '
            'from uam_core.control.quad import QuadController; '
            'print(kernels.ENABLED, Clik(p, 0.001)._fast, build_plant(p)._rk4, '
            'QuadController(p, 0.001)._fast, build_plant(p).mixer._fast)')
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, '-c', code], cwd=root, capture_output=True,
                         text=True, env={**os.environ, 'UAM_KERNELS': '0',
                                         'PYTHONPATH': os.pathsep.join(sys.path)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['False', 'None', 'None', 'False', 'None']


def _blocks(p, h, compiled, monkeypatch):
    """The two controllers built with the kernels on or off (read at construction)."""
    monkeypatch.setattr(kernels, 'ENABLED', compiled)
    quad, arm = QuadController(p, h), ComputedTorque(p, h)
    assert quad._fast == compiled and arm._fast == compiled
    return quad, arm


def _random_tick(rng, t):
    """A measurement and references of a random state near hover (tuples, as on the wire)."""
    u = rng.uniform
    meas = Measurement(t, tuple(u(-1, 1, 3)), tuple(u(-1, 1, 3)), tuple(u(-0.4, 0.4, 3)),
                       tuple(u(-2, 2, 3)), tuple(u(-1, 1, 2)), tuple(u(-2, 2, 2)))
    ref = References(t, tuple(u(-1, 1, 6)), tuple(u(-1, 1, 6)), tuple(u(-3, 3, 6)), None)
    return meas, ref


# Every option the kernels read, on: the STWCA bounds and implicit discretisation, the
# thrust filter, the PID's feed-forward, the UAV-only mass, a slow attitude filter.
OPTIONS = [{}, {'control.stwca.gain_floor': 0.2, 'control.stwca.gain_ceiling': 3.0,
                'control.thrust_filter': 0.02, 'control.pid.feedforward': 'full',
                'control.mass_model': 'uav', 'control.attitude_reference_filter': 0.05},
           {'control.stwca.discretisation': 'implicit', 'control.stwca.gain_floor': 0.5}]


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('options', range(len(OPTIONS)))
def test_compiled_controllers_are_the_python_classes_tick_by_tick(load, monkeypatch, law,
                                                                  options):
    p = load(controller=law, **OPTIONS[options])
    h = 1.0 / p['rates.control']
    ref_blocks = _blocks(p, h, False, monkeypatch)
    fast_blocks = _blocks(p, h, True, monkeypatch)
    rng = np.random.default_rng(3 + options)
    for k in range(400):
        meas, ref = _random_tick(rng, k * h)
        if k == 200:  # a live gain change: states kept, gains taken by both alike
            for quad, arm in (ref_blocks, fast_blocks):
                quad.set_params({**p, 'control.attitude_reference_filter': 0.01})
                arm.set_params(p)
        for a, b in zip(ref_blocks, fast_blocks):
            u_ref, u_fast = a.step(meas, ref), b.step(meas, ref)
            assert np.array_equal(u_ref, u_fast), (k, type(a).__name__, u_ref, u_fast)
            assert a.diagnostics() == b.diagnostics(), k
    quad_ref, quad_fast = ref_blocks[0], fast_blocks[0]
    assert np.array_equal(quad_ref._ls, quad_fast._ls)
    assert np.array_equal(quad_ref._s, quad_fast._s)
    if law in STW_LAWS:  # the adapted gains moved and are read back as the node reads them
        assert quad_fast.inner['roll'].stw.k1 != p[f'control.{law}.roll.k1_0']


def test_compiled_rotor_speeds_are_the_mixer_bit_for_bit(load, monkeypatch):
    uav = PhysicalParams.from_params(load()).uav
    monkeypatch.setattr(kernels, 'ENABLED', False)
    ref = Mixer(uav)
    monkeypatch.setattr(kernels, 'ENABLED', True)
    fast = Mixer(uav)
    assert ref._fast is None and fast._fast is not None
    rng = np.random.default_rng(8)
    hover = 20.0
    clipped = 0
    for i in range(3000):
        # within reach, then beyond it on each part: thrust, roll/pitch, yaw, all at once
        scale = (0.1, 1.0, 5.0, 30.0)[i % 4]
        wrench = np.array([hover, 0.0, 0.0, 0.0]) + rng.normal(0.0, scale * np.array(
            [2.0, 0.1, 0.1, 0.05]))
        a, b = ref.rotor_speeds(wrench), fast.rotor_speeds(wrench)
        assert np.array_equal(a, b), (wrench, a, b)
        clipped += not np.allclose(ref.wrench(a), wrench)
    assert clipped > 500  # the limits were reached often


def _whole_run(p, duration, compiled_blocks, monkeypatch):
    """A batch run whose controllers and mixer are compiled or the reference classes.

    The CLIK's and the RK4's kernels run in both (their own tests above): what differs
    is the blocks of this module's kernels only.
    """
    monkeypatch.setattr(kernels, 'ENABLED', True)
    sim = Simulation(p)
    if not compiled_blocks:
        sim.quad, sim.arm = _blocks(p, sim.tc, False, monkeypatch)
        sim.plant.mixer = Mixer(sim.plant.phys.uav)
        assert sim.plant.mixer._fast is None
    sim.run(duration)
    return sim.trace.arrays()


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('scenario', ['nominal', 'uav_force_x', 'tip_mass'])
def test_whole_runs_compiled_agree_with_the_python_classes(load, monkeypatch, law,
                                                           scenario):
    """Three-second runs of each law and scenario: the same trace to 1e-12, in fact exactly.

    The force starts at 1 s and the payload is picked up at 1.5 s, inside the run.
    """
    p = load(scenario, law, **{'scenario.uav_force_start': 1.0,
                               'scenario.tip_weight_start': 1.5 if scenario == 'tip_mass'
                               else 0.0})
    fast = _whole_run(p, 3.0, True, monkeypatch)
    ref = _whole_run(p, 3.0, False, monkeypatch)
    assert len(fast['t']) == 3000
    for name, a in fast.items():
        assert np.abs(a - ref[name]).max(initial=0.0) <= 1e-12, name
        assert np.array_equal(a, ref[name]), name
    if law != 'pid':
        assert np.abs(fast['gains']).min() > 0.0  # the K1, K2 columns are recorded
