"""The paper's comparison (section IV) on the README's 30 s runs of all three scenarios.

The claims asserted are the README's ("Reproduction (measured)"), with margins from the
measured numbers (30 s, multibody plant, 1 kHz; 2026-12-15):
  * STWCA's end-effector rotation RMSE is below PID's by 10 to 120 times (measured 16.0,
    10.4, 122.5) and close to the paper's own STWCA figures (within a factor of 2; ours
    4.92e-4, 8.46e-4, 6.13e-4 against 6.88e-4, 0.0011, 7.13e-4);
  * mass loading multiplies PID's rotation RMSE by about 10 (measured 9.6) and STWCA's by
    about 1.2 (measured 1.25);
  * STWCA's input variation is several times PID's (Fig. 11).
Position RMSE is printed but not asserted: with the paper's gains our PID wins on position
in the disturbed scenarios (see README), and a test must not pretend otherwise.
"""

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from uam_core.schedule import Simulation

from conftest import CONFIG, ROOT

DURATION = 30.0  # s: the README's runs
PAPER_STWCA_ROT = {'nominal': 6.8767e-4, 'uav_force_x': 0.0011, 'tip_mass': 7.1349e-4}

# One run in a process of its own: the six are independent, two at a time on two cores.
# The metrics come back as JSON, whose floats are Python's repr: the same numbers bit for
# bit as a run in this process (test_runs_are_deterministic checks a run is repeatable).
RUN = """
import json, sys
from pathlib import Path
from uam_core import params
from uam_core.schedule import Simulation
config, scen, ctrl, duration = Path(sys.argv[1]), sys.argv[2], sys.argv[3], float(sys.argv[4])
p = params.load(params.config_files(config, scen, ctrl))
print(json.dumps(Simulation(p).run(duration)))
"""


def _run(case, duration=DURATION):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT / 'src' / 'uam_core'), os.environ.get('PYTHONPATH', '')]))
    r = subprocess.run([sys.executable, '-c', RUN, str(CONFIG), *case, str(duration)],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.splitlines()[-1])


@pytest.fixture(scope='module')
def results():
    cases = [(scen, ctrl) for scen in ('nominal', 'uav_force_x', 'tip_mass')
             for ctrl in ('stwca', 'pid')]
    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(cases, pool.map(_run, cases)))


@pytest.mark.parametrize('scenario', ['nominal', 'uav_force_x', 'tip_mass'])
def test_stwca_rotation_rmse_10_to_120_times_below_pid(results, scenario):
    s, p = results[scenario, 'stwca'], results[scenario, 'pid']
    ratio = p['rot_rmse'] / s['rot_rmse']
    print(f"{scenario}: pos STWCA {s['pos_rmse']:.4f} PID {p['pos_rmse']:.4f}; "
          f"rot STWCA {s['rot_rmse']:.3g} PID {p['rot_rmse']:.3g} (x{ratio:.1f})")
    assert 10.0 <= ratio <= 130.0, ratio
    assert 0.5 <= s['rot_rmse'] / PAPER_STWCA_ROT[scenario] <= 2.0, s['rot_rmse']


def test_tip_mass_multiplies_pid_rotation_error_by_about_10_and_stwca_by_1_2(results):
    """Paper IV-B2: with mass loading, STWCA is far less affected than PID."""
    pid_ratio = results['tip_mass', 'pid']['rot_rmse'] / results['nominal', 'pid']['rot_rmse']
    stw_ratio = results['tip_mass', 'stwca']['rot_rmse'] / results['nominal', 'stwca']['rot_rmse']
    print(f'tip_mass / nominal rotation RMSE: PID x{pid_ratio:.2f}, STWCA x{stw_ratio:.3f}')
    assert 8.0 <= pid_ratio <= 12.0, pid_ratio
    assert 1.1 <= stw_ratio <= 1.4, stw_ratio


@pytest.mark.parametrize('scenario', ['nominal', 'uav_force_x', 'tip_mass'])
def test_stwca_input_variation_is_several_times_pids(results, scenario):
    """Fig. 11: the torques STWCA commands vary several times more than PID's.

    Fig. 11: the torques STWCA commands vary several times more than PID's (measured
    3.1x to 80x on U2, U3, tau1, tau2; U1 and U4 only 1.6x to 13x, not asserted).
    """
    s = results[scenario, 'stwca']['variation']
    p = results[scenario, 'pid']['variation']
    print(scenario, {k: round(s[k] / p[k], 1) for k in s})
    for name in ('U2', 'U3', 'tau1', 'tau2'):
        assert s[name] > 2.5 * p[name], (name, s[name], p[name])


def test_runs_are_deterministic(load):
    a = Simulation(load()).run(1.0)
    b = Simulation(load()).run(1.0)
    assert a['pos_rmse'] == b['pos_rmse'] and a['rot_rmse'] == b['rot_rmse']
    c = _run(('nominal', 'stwca'), 1.0)  # a run of its own process, as results' are
    assert c['pos_rmse'] == a['pos_rmse'] and c['rot_rmse'] == a['rot_rmse']
    assert c['variation'] == a['variation']
