"""End to end: the `uam` command line as a user runs it (batch side)."""

import json
import os
import subprocess
import sys

import numpy as np

from conftest import ROOT


def uam(*args, cwd=ROOT):
    env = {**os.environ, 'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools'}
    return subprocess.run([sys.executable, '-m', 'uam_tools.cli', *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


def test_batch_json_has_metrics_and_timing(tmp_path):
    out = tmp_path / 'ts.csv'
    r = uam('batch', '--scenario', 'tip_mass', '--controller', 'pid', '--duration', '0.5',
            '--json', '--out', str(out))
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    for key in ('pos_rmse', 'rot_rmse', 'sim_time', 'wall_time', 'steps_per_second',
                'real_time_factor', 'variation'):
        assert key in m
    assert m['sim_time'] == 0.5 and m['steps'] == 500 and m['scenario'] == 'tip_mass'
    data = np.genfromtxt(out, delimiter=',', names=True)
    assert len(data) == 500 and data['t'][-1] == 0.499
    assert np.sqrt(np.mean(data['e_pos'] ** 2)) == m['pos_rmse'] or abs(
        np.sqrt(np.mean(data['e_pos'] ** 2)) - m['pos_rmse']) < 1e-9


def test_paper_batch_writes_table_and_figures(tmp_path):
    r = uam('paper', '--batch', '--duration', '0.3', '--out', str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert 'paper' in r.stdout and 'tip_mass' in r.stdout
    for name in ('fig5_trajectory_nominal.png', 'fig6_errors_nominal.png',
                 'fig7_inputs_nominal.png', 'fig8_errors_uav_force_x.png',
                 'fig9_errors_tip_mass.png', 'fig10_normalised_rmse.png',
                 'fig11_normalised_variation.png', 'rmse_table.txt', 'metrics.json'):
        f = tmp_path / name
        assert f.is_file(), name
        assert name.endswith(('.txt', '.json')) or f.stat().st_size > 1000, name
    assert len(json.loads((tmp_path / 'metrics.json').read_text())) == 6


def test_plant_choice_and_unknown_controller(tmp_path):
    r = uam('batch', '--plant', 'paper', '--duration', '0.2', '--json', '--out',
            str(tmp_path / 'a.csv'))
    assert r.returncode == 0 and json.loads(r.stdout)['plant'] == 'paper'
    r = uam('batch', '--controller', 'lqr', '--duration', '0.2')
    assert r.returncode == 2 and 'no such controller "lqr"' in r.stderr
    assert r.stderr.count('\n') == 1
