"""Batch-mode speed: the nominal 30 s helix at 1 kHz physics and control (issue 2).

Prints steps per second and the real-time factor of the coupled simulation (plant with
RK4, CLIK, quadrotor and arm controllers, the encode/decode of every signal and the
recording of the time series), and the plant step alone for comparison. Run pinned to one
core, as the target says:  taskset -c 0 .venv/bin/python benchmarks/bench_batch.py
(UAM_KERNELS=0 in front: the same with the reference Python instead of uam_core.kernels;
--reference: both, alternated, and their ratio; --blocks: each block's call alone, CPU
time a call, to see where the tick goes). The CPU time of the process is printed
beside the wall time: on a shared machine the wall time holds other processes' turns too.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / 'uam_core')]

from uam_core import kernels, params  # noqa: E402
from uam_core.schedule import Simulation, build_plant  # noqa: E402
from uam_core.signals import decode_state, encode_state  # noqa: E402

TARGET_STEPS_PER_SECOND = 20000.0
ROTORPY_STEPS_PER_SECOND = 550.0  # docs/design.md section 8, quadrotor only, measured here
COMPILED = kernels.ENABLED  # as the environment says (UAM_KERNELS)


def timed_run(p: dict, duration: float, compiled: bool) -> tuple[dict, float]:
    """One batch run with the kernels on or off: (its result, this process's CPU time [s])."""
    kernels.ENABLED = compiled  # read when the blocks are built
    try:
        sim = Simulation(p)
        sim.run(0.01)  # the kernels compiled or loaded from their cache before the clock
        sim = Simulation(p)
        c0 = time.process_time()
        r = sim.run(duration)
        return r, time.process_time() - c0
    finally:
        kernels.ENABLED = COMPILED


def block_times(p: dict, calls: int = 3000, repeat: int = 3) -> dict:
    """Each block's call alone, at the state of 1 s into the helix: CPU time [us] a call.

    The best of ``repeat`` rounds, the blocks alternated in each round. Called again and
    again on one state, a block runs with warm caches: the sum is below a tick's cost.

    :param p: the run's parameters; ``calls`` the calls timed a round.
    :return: microseconds a call by block name.
    """
    sim = Simulation(p)
    sim.run(1.0)
    pl = sim.plant
    odom, joints = encode_state(pl.q_full(), pl.v_full(), pl.effort)
    meas = decode_state(1.0, odom, joints)
    clik = sim.clik
    ref = clik.step(meas).wire()
    wrench, effort, force = sim.quad.step(meas, ref), sim.arm.step(meas, ref), np.zeros(3)
    n = sim.trace.n

    def record():
        sim._record(1.0, meas, ref, wrench)
        sim.trace.n = n  # the same row again

    blocks = {'CLIK step (eq. 21)': lambda: clik.step(meas),
              'quadrotor controller': lambda: sim.quad.step(meas, ref),
              'arm controller': lambda: sim.arm.step(meas, ref),
              'set_commands (mixer)': lambda: pl.set_commands(wrench, effort, force),
              'plant RK4 step': pl.step,
              'encode + decode': lambda: decode_state(1.0, *encode_state(
                  pl.q_full(), pl.v_full(), pl.effort)),
              'trace row + pose': record}
    best = {}
    for _ in range(repeat):
        for name, call in blocks.items():
            c0 = time.process_time()
            for _ in range(calls):
                call()
            us = (time.process_time() - c0) / calls * 1e6
            best[name] = min(best.get(name, us), us)
    return best


def main():
    """Run the batch benchmark and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=30.0)
    ap.add_argument('--controller', default='stwca')
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--reference', action='store_true',
                    help='also time the reference Python (kernels off), alternated with '
                         'the kernels, and print the ratio')
    ap.add_argument('--blocks', action='store_true',
                    help="also time each block's call alone (CPU time a call)")
    args = ap.parse_args()
    p = params.load(params.config_files(ROOT / 'config', 'nominal', args.controller))
    p['rates.physics'] = p['rates.control'] = 1000.0
    modes = [COMPILED] + ([False] if args.reference and COMPILED else [])
    best, cpu = {}, {}
    for _ in range(args.repeat):
        for mode in modes:  # alternated: the same moments of the machine's other load
            r, c = timed_run(p, args.duration, mode)
            if mode not in best or r['wall_time'] < best[mode]['wall_time']:
                best[mode] = r
            cpu[mode] = min(cpu.get(mode, c), c)
    # The plant step alone, same machine, same moment: the ratio is what is comparable.
    plant_us = {}
    for kind in ('multibody', 'paper'):
        plant = build_plant({**p, 'scenario.plant': kind})
        n = 5000
        t0 = time.perf_counter()
        for _ in range(n):
            plant.step()
        plant_us[kind] = (time.perf_counter() - t0) / n * 1e6
    b = best[COMPILED]
    sps = b['steps_per_second']
    print(f"nominal helix, {args.controller}, {b['sim_time']:.0f} s at 1 kHz physics and control")
    kernels = ('compiled (uam_core.kernels)' if COMPILED
               else 'off: the reference Python (UAM_KERNELS=0 or no numba)')
    print(f"  kernels              {kernels}")
    print(f"  wall time            {b['wall_time']:.3f} s (best of {args.repeat})")
    print(f"  coupled steps/s      {sps:.0f}   (target {TARGET_STEPS_PER_SECOND:.0f}; "
          f"{sps / TARGET_STEPS_PER_SECOND:.2f} of it)")
    print(f"  real-time factor     {b['real_time_factor']:.1f}x   (target 20x)")
    # This process's own CPU time: what the run takes when nothing else wants core 0
    # (on a shared, loaded machine the wall time also holds the other processes' turns).
    c = cpu[COMPILED]
    print(f"  CPU time             {c:.3f} s (best): {b['steps'] / c:.0f} steps/s, "
          f"{b['sim_time'] / c:.1f}x real time, {1e6 * c / b['steps']:.1f} us a tick")
    print(f"  per tick             {1e6 / sps:.1f} us, of which plant RK4 step "
          f"{plant_us['multibody']:.1f} us")
    print(f"  paper plant (eqs. 1-18) RK4 step {plant_us['paper']:.1f} us "
          f"({plant_us['paper'] / plant_us['multibody']:.1f}x the multibody step)")
    rotorpy = sps / ROTORPY_STEPS_PER_SECOND
    print(f"  vs RotorPy (quadrotor only, docs/design.md 8): {rotorpy:.0f}x")
    if False in best and COMPILED:
        ref = best[False]
        print(f"  reference Python     wall {ref['wall_time']:.3f} s, CPU {cpu[False]:.3f} s "
              f"({ref['steps'] / cpu[False]:.0f} steps/s): the kernels take "
              f"{ref['wall_time'] / b['wall_time']:.2f}x less wall time, "
              f"{cpu[False] / c:.2f}x less CPU time")

    if args.blocks:
        kind = 'compiled' if COMPILED else 'reference Python'
        print(f'  blocks alone ({kind}, CPU time a call, best of 3 x 3000 calls):')
        for name, us in block_times(p).items():
            print(f'    {name:24s} {us:6.1f} us')


if __name__ == '__main__':
    main()
