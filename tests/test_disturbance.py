"""Tests of the disturbances beyond the step (issue 9, item 4), in batch and on the graph.

Disturbances beyond the step (issue 9, item 4): Dryden turbulence (variance and
correlation time), the 1-cosine gust and the sinusoidal force (shape), seeding, and the
same force and run (a payload picked up in flight too; its physics in
tests/test_payload_pickup.py) in batch mode and on the node graph, bit for bit.
"""

import math
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_core import params as params_mod  # noqa: E402
from uam_core.disturbance import Disturbance, Dryden  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402


def _autocorrelation(y):
    y = y - y.mean()
    n = len(y)
    f = np.fft.rfft(y, 2 * n)
    r = np.fft.irfft(f * np.conj(f))[:n]
    return r / r[0]


def test_dryden_variance_and_correlation_time_within_10_percent():
    tc, V = 0.02, 5.0
    sigma, lengths = (1.2, 0.8, 0.4), (5.0, 5.0, 2.0)
    d = Dryden(sigma, lengths, V, tc, seed=3)
    n = 100_000  # 2000 s: about 2000 correlation times of u
    d.at(n - 1)
    s = d.samples[:n]
    for j in range(3):
        assert s[:, j].std() == pytest.approx(sigma[j], rel=0.10), j
        T = lengths[j] / V
        rho = _autocorrelation(s[:, j])
        measured = np.argmax(rho < math.exp(-1)) * tc  # where it falls to 1/e
        if j == 0:  # exp(-tau / T)
            theory = T
        else:  # exp(-tau / T) (1 - tau / (2 T))
            theory = brentq(lambda t: math.exp(-t / T) * (1 - t / (2 * T)) - math.exp(-1),
                            1e-9, 2 * T)
        assert measured == pytest.approx(theory, rel=0.10), (j, measured, theory)
    # the second-order form: its autocorrelation dips below zero near tau = 2T, u's never
    rho_v = _autocorrelation(s[:, 1])
    lag = int(round(3 * lengths[1] / V / tc))
    assert rho_v[lag] < 0 < _autocorrelation(s[:, 0])[lag]


def test_dryden_is_seeded_and_does_not_depend_on_the_order_of_asking():
    a = Dryden((1.0, 1.0, 0.5), (15.0, 15.0, 2.0), 4.0, 0.001, seed=5)
    b = Dryden((1.0, 1.0, 0.5), (15.0, 15.0, 2.0), 4.0, 0.001, seed=5)
    c = Dryden((1.0, 1.0, 0.5), (15.0, 15.0, 2.0), 4.0, 0.001, seed=6)
    late = b.at(9000).copy()  # b asked out of order, past one chunk first
    seq = np.array([a.at(k) for k in range(9001)])
    assert np.array_equal(seq[9000], late)
    assert np.array_equal(seq, np.array([b.at(k) for k in range(9001)]))
    assert not np.array_equal(seq[:100], np.array([c.at(k) for k in range(100)]))


def _params(load, **kw):
    p = load()
    p.update(kw)
    return p


def test_one_minus_cosine_gust_shape(load):
    p = _params(load, **{'scenario.wind.drag_coefficient': 0.1,
                         'scenario.gust.amplitude': (3.0, 0.0, -1.0),
                         'scenario.gust.start': 2.0, 'scenario.gust.length': 1.0})
    d = Disturbance(p)
    assert np.array_equal(d.wind(1.999), np.zeros(3))
    assert np.allclose(d.wind(2.5), (3.0, 0.0, -1.0), rtol=0, atol=1e-15)
    assert np.allclose(d.wind(2.25), (1.5, 0.0, -0.5), rtol=0, atol=1e-15)
    assert np.allclose(d.wind(2.25), d.wind(2.75), rtol=0, atol=1e-15)  # symmetric
    assert np.allclose(d.wind(3.0), 0.0, atol=1e-15)
    assert np.array_equal(d.wind(3.001), np.zeros(3))
    w = d.wind(2.4)
    assert np.array_equal(d.force_world(2.4), 0.1 * np.linalg.norm(w) * w)


def test_sinusoidal_force_shape(load):
    p = _params(load, **{'scenario.sine_force.amplitude': (0.0, 2.0, 0.0),
                         'scenario.sine_force.frequency': 0.5,
                         'scenario.sine_force.start': 1.0})
    d = Disturbance(p)
    assert np.array_equal(d.force_world(0.999), np.zeros(3))
    assert d.force_world(1.5)[1] == pytest.approx(2.0, abs=1e-12)  # a quarter period on
    assert d.force_world(2.5)[1] == pytest.approx(-2.0, abs=1e-12)
    assert d.force_world(3.0)[1] == pytest.approx(0.0, abs=1e-12)
    p['scenario.uav_force'], p['scenario.uav_force_start'] = (1.5, 0.0, 0.0), 0.0
    assert np.allclose(Disturbance(p).force_world(1.5), (1.5, 2.0, 0.0), atol=1e-12)


def test_turbulence_force_has_the_mean_wind_drag_and_starts_on_time(load):
    p = _params(load, **{'scenario.wind.speed': 4.0, 'scenario.wind.drag_coefficient': 0.05,
                         'scenario.wind.start': 1.0,
                         'scenario.dryden.intensity': (1.0, 1.0, 0.5),
                         'scenario.dryden.scale_length': (2.0, 2.0, 1.0)})
    d = Disturbance(p)
    assert np.array_equal(d.force_world(0.999), np.zeros(3))
    f = np.array([d.force_world(k * 0.001)[0] for k in range(1000, 21000)])
    assert f.mean() == pytest.approx(0.05 * 16.0, rel=0.25)  # k V^2 plus the turbulence
    assert f.std() > 0.05
    assert np.array_equal(Disturbance(p).force_world(12.345), d.force_world(12.345))


def test_turbulence_without_a_mean_wind_is_refused(load):
    p = _params(load, **{'scenario.dryden.intensity': (1.0, 0.0, 0.0)})
    with pytest.raises(params_mod.ParamError, match='scenario.wind.speed: must be > 0'):
        Disturbance(p)
    p.update({'scenario.wind.speed': 3.0, 'scenario.dryden.seed': 1.5})
    with pytest.raises(params_mod.ParamError, match='scenario.dryden.seed: 1.5 is not a whole'):
        Disturbance(p)


def test_no_further_disturbance_is_the_step_as_before(load):
    d = Disturbance(load('uav_force_x'))
    assert d.extra is False
    assert d.force_world(4.999).tolist() == [0.0, 0.0, 0.0]
    assert d.force_world(5.0).tolist() == [1.5, 0.0, 0.0]


def test_wind_gust_sine_and_pickup_in_batch_equal_the_graph_bit_for_bit(tmp_path, domain):
    from uam_tools import graph
    from uam_tools.results import load_trace
    config = Path(__file__).resolve().parents[1] / 'config'
    extra = tmp_path / 'd.yaml'
    extra.write_text(textwrap.dedent('''\
        /**:
          ros__parameters:
            scenario:
              tip_weight: 1.3
              tip_weight_start: 0.8
              wind:
                start: 0.2
              gust:
                amplitude: [2.0, 1.0, 0.0]
                start: 0.5
                length: 0.6
              sine_force:
                amplitude: [0.0, 0.0, 0.5]
                frequency: 2.0
                start: 0.1
        '''))
    duration = 1.5
    wind = config / 'sweeps' / 'wind.params.yaml'
    files = params_mod.config_files(config, 'nominal', 'stwca') + [wind, extra]
    sim = Simulation(params_mod.load(files))
    for _ in range(int(round(duration / sim.tc))):
        sim.tick()
    batch = sim.trace.arrays()
    force = np.array([sim.disturbance.force_world(k * sim.tc) for k in range(sim.k)])
    assert np.ptp(force, axis=0).min() > 0.1  # every axis disturbed, not a constant
    assert sim.plant.model.payload_mass == pytest.approx(1.3 / sim.p['gravity'])  # picked up
    trace = tmp_path / 'trace.npz'
    graph.run_graph(config, 'nominal', 'stwca', duration=duration, progress=False,
                    json_out=None, trace_file=trace, domain_id=domain,
                    extra_params=[str(wind), str(extra)])
    g = load_trace(trace)
    assert np.array_equal(g['force'], force)
    for name in ('q', 'v', 'wrench_cmd', 'wrench'):
        n = len(batch['t'])
        assert np.array_equal(g[name].reshape(n, -1), batch[name].reshape(n, -1)), name
