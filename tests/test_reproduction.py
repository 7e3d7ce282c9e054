"""The paper's comparison (section IV) on shortened runs of all three scenarios.

STWCA's end-effector rotation RMSE is below PID's in every scenario, as in the paper.
Position RMSE is printed beside it but not asserted: with the paper's gains our PID wins
on position in the disturbed scenarios (see README, "Reproduction"), and a test must not
pretend otherwise.
"""

import pytest

from uam_core.schedule import Simulation

DURATION = 12.0  # s: past the 3 s ramp and one full turn of the helix


@pytest.fixture(scope='module')
def results():
    from uam_core import params
    from conftest import CONFIG
    out = {}
    for scen in ('nominal', 'uav_force_x', 'tip_mass'):
        for ctrl in ('stwca', 'pid'):
            p = params.load(params.config_files(CONFIG, scen, ctrl))
            out[scen, ctrl] = Simulation(p).run(DURATION)
    return out


@pytest.mark.parametrize('scenario', ['nominal', 'uav_force_x', 'tip_mass'])
def test_stwca_rotation_rmse_below_pid(results, scenario):
    s, p = results[scenario, 'stwca'], results[scenario, 'pid']
    print(f"{scenario}: pos STWCA {s['pos_rmse']:.4f} PID {p['pos_rmse']:.4f}; "
          f"rot STWCA {s['rot_rmse']:.5f} PID {p['rot_rmse']:.5f}")
    assert s['rot_rmse'] < p['rot_rmse']


def test_tip_mass_hurts_pid_rotation_much_more_than_stwca(results):
    """Paper IV-B2: with mass loading, STWCA is far less affected than PID."""
    pid_ratio = results['tip_mass', 'pid']['rot_rmse'] / results['nominal', 'pid']['rot_rmse']
    stw_ratio = results['tip_mass', 'stwca']['rot_rmse'] / results['nominal', 'stwca']['rot_rmse']
    assert pid_ratio > 3.0 and pid_ratio > 2.0 * stw_ratio


def test_runs_are_deterministic(load):
    a = Simulation(load()).run(1.0)
    b = Simulation(load()).run(1.0)
    assert a['pos_rmse'] == b['pos_rmse'] and a['rot_rmse'] == b['rot_rmse']
