"""The compiled kernels (uam_core.kernels, issue 9 item 6) against the readable Python.

* RK4: the compiled bookkeeping is the reference Plant.step, bit for bit;
* CLIK: the kernel agrees with the matrix form Clik._rate (numpy, LAPACK) to 1e-12 at
  many configurations; compiled, it is its own Python source run by CPython bit for bit
  over a whole run (the explicit STWCA amplifies any last-bit difference, so a whole run
  can only agree to 1e-12 by agreeing exactly; see uam_core/kernels/clik_fast.py);
* UAM_KERNELS=0 runs the reference.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from uam_core import kernels
from uam_core.clik import Clik
from uam_core.kernels import clik_fast, rk4_fast
from uam_core.schedule import Simulation, build_plant


def test_kernels_are_on_and_compiled():
    # numba is pinned (requirements.txt): the kernels run, not their Python fallback
    assert kernels.ENABLED
    assert hasattr(rk4_fast.stage, 'py_func') and hasattr(clik_fast.clik_rate, 'py_func')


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
            'print(kernels.ENABLED, Clik(p, 0.001)._fast, build_plant(p)._rk4)')
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, '-c', code], cwd=root, capture_output=True,
                         text=True, env={**os.environ, 'UAM_KERNELS': '0',
                                         'PYTHONPATH': os.pathsep.join(sys.path)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['False', 'None', 'None']
