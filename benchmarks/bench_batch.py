"""Batch-mode speed: the nominal 30 s helix at 1 kHz physics and control (issue 2).

Prints steps per second and the real-time factor of the coupled simulation (plant with
RK4, CLIK, quadrotor and arm controllers, the encode/decode of every signal and the
recording of the time series), and the plant step alone for comparison. Run pinned to one
core, as the target says:  taskset -c 0 .venv/bin/python benchmarks/bench_batch.py
"""

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / 'uam_core')]

from uam_core import params  # noqa: E402
from uam_core.schedule import Simulation, build_plant  # noqa: E402

TARGET_STEPS_PER_SECOND = 20000.0
ROTORPY_STEPS_PER_SECOND = 550.0  # docs/design.md section 8, quadrotor only, measured here


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=30.0)
    ap.add_argument('--controller', default='stwca')
    ap.add_argument('--repeat', type=int, default=3)
    args = ap.parse_args()
    p = params.load(params.config_files(ROOT / 'config', 'nominal', args.controller))
    p['rates.physics'] = p['rates.control'] = 1000.0
    best = None
    for _ in range(args.repeat):
        sim = Simulation(p)
        r = sim.run(args.duration)
        if best is None or r['wall_time'] < best['wall_time']:
            best = r
    # The plant step alone, same machine, same moment: the ratio is what is comparable.
    plant_us = {}
    for kind in ('multibody', 'paper'):
        plant = build_plant({**p, 'scenario.plant': kind})
        n = 5000
        t0 = time.perf_counter()
        for _ in range(n):
            plant.step()
        plant_us[kind] = (time.perf_counter() - t0) / n * 1e6
    sps = best['steps_per_second']
    print(f"nominal helix, {args.controller}, {best['sim_time']:.0f} s at 1 kHz physics and control")
    print(f"  wall time            {best['wall_time']:.3f} s (best of {args.repeat})")
    print(f"  coupled steps/s      {sps:.0f}   (target {TARGET_STEPS_PER_SECOND:.0f}; "
          f"{sps / TARGET_STEPS_PER_SECOND:.2f} of it)")
    print(f"  real-time factor     {best['real_time_factor']:.1f}x   (target 20x)")
    print(f"  per tick             {1e6 / sps:.1f} us, of which plant RK4 step "
          f"{plant_us['multibody']:.1f} us")
    print(f"  paper plant (eqs. 1-18) RK4 step {plant_us['paper']:.1f} us "
          f"({plant_us['paper'] / plant_us['multibody']:.1f}x the multibody step)")
    print(f"  vs RotorPy (quadrotor only, docs/design.md 8): {sps / ROTORPY_STEPS_PER_SECOND:.0f}x")


if __name__ == '__main__':
    main()
