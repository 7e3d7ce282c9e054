"""A chaos run (issue 12): N runs with a fault each, their reports against their bags.

N recorded lockstep runs, each with one fault drawn at random, and whether what the run
reported agrees with what its bag holds.

    .venv/bin/python benchmarks/chaos.py [--runs 20] [--seed 1] [--duration 4]

Faults: SIGKILL of the graph's process (the container, or a node when isolated) or of the
recorder at a random time; SIGSTOP of one of them for 0.5-3 s (then SIGCONT); a foreign
node publishing wrenches on the run's domain; one byte of the finished bag flipped. For
each run it prints the fault, what the run reported (ok, degraded, or the failure line)
and the verdict. Consistent means:

- the run reported ok: the bag is intact, its uam_run_status says complete, and it holds
  exactly what was published;
- the run reported a failure or degradation: the bag says incomplete (uam_run_status
  complete false), or it cannot be read whole (the recorder itself was killed);
- a byte flipped after the run: `bag check` no longer calls the bag intact, or the byte
  fell where a reader does not look (then it still holds every message it held).

Exit status 1 if any run is inconsistent. Every process a run starts is stopped by the run
itself (uam_tools.graph); the foreign node lives in this process.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from uam_tools import bag, graph  # noqa: E402
from uam_tools.domains import allocate_domain_id  # noqa: E402

CONFIG = ROOT / 'config'
FAULTS = ('kill graph', 'kill recorder', 'stop graph', 'stop recorder', 'foreign wrench',
          'flip a byte', 'none')


def _when_ticking(procs, seconds, action):
    """Run `action()` `seconds` after the plant's first answered tick, in a thread."""
    driver = procs.get('sim_node') or procs.get('uam_container')

    def later():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            text = driver.log.read_text(errors='replace') if driver.log.exists() else ''
            if 'tick 0 answered' in text:
                break
            time.sleep(0.02)
        time.sleep(seconds)
        try:
            action()
        except ProcessLookupError:  # the run ended first
            pass
    threading.Thread(target=later, daemon=True).start()


def _target(procs, which, rng):
    if which == 'recorder':
        return 'recorder', procs['recorder']
    names = [n for n in procs if n != 'recorder']
    name = rng.choice(names)
    return name, procs[name]


def _foreign(domain):
    """A node answering each /clock with a large wrench; returns stop()."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('chaos_intruder', context=ctx)
    pub = node.create_publisher(WrenchStamped, '/uam/cmd/wrench', 10)

    def answer(clock):
        m = WrenchStamped()
        m.header.stamp = clock.clock
        m.header.frame_id = 'base_link'
        m.wrench.torque.x = 5.0
        pub.publish(m)
    node.create_subscription(Clock, '/clock', answer, 100)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    running = [True]

    def spin():
        while running[0]:
            ex.spin_once(timeout_sec=0.01)
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()

    def stop():
        running[0] = False
        thread.join(5)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return stop


def _verdict(fault: str, reported: str, ok: bool, path: Path, published: dict,
             before: dict | None) -> tuple[bool, str]:
    if not path.exists():
        return (not ok), 'no bag'
    report = bag.check(path)
    status = report.metadata.get('uam_run_status', {})
    # the graph's topics (the bag has /parameter_events, and composed /tf and the URDF, too)
    graph_msgs = {t: report.messages.get(t, 0) for t in published}
    if fault == 'flip a byte':
        if not report.readable:
            return True, f'bag check: {report.error[:90]}'
        same = before is not None and report.messages == before
        return same, 'the flipped byte is not read; every message still there' if same \
            else 'bag reads intact but lost messages'
    if ok:
        good = (report.readable and status.get('complete') == 'true'
                and graph_msgs == published)
        return good, ('intact, complete, all published recorded' if good else
                      f'readable {report.readable}, status {status}, '
                      f'{sum(graph_msgs.values())} of {sum(published.values())} messages')
    if not report.readable:
        return True, f'bag unreadable as whole ({report.error[:70]})'
    said = status.get('complete') == 'false'
    return said, f'bag marked incomplete: {status.get("problems", "")[:80]}' if said else \
        f'bag claims complete after: {reported}'


def one_run(i: int, rng: random.Random, duration: float, tmp: Path) -> bool:
    """Run run ``i`` with a fault drawn from ``rng``, print it; return whether consistent.

    :param i: the run's number (for the printout).
    :param rng: the random source of the fault and its timing.
    :param duration: simulated seconds of the run.
    :param tmp: a scratch folder for its bag and logs.
    :return: True if what the run reported agrees with its bag.
    """
    fault = rng.choice(FAULTS)
    isolated = rng.random() < 0.3
    at = rng.uniform(0.1, 1.0)
    path = tmp / f'chaos-{i}.mcap'
    what = fault
    stop_foreign = None
    published: dict = {}
    before = None
    with allocate_domain_id() as lease:
        def on_started(procs, domain_id):
            nonlocal what
            if fault.startswith('kill') or fault.startswith('stop'):
                name, proc = _target(procs, fault.split()[1], rng)
                if fault.startswith('kill'):
                    what = f'SIGKILL {name} at +{at:.2f} s'
                    _when_ticking(procs, at, lambda: os.killpg(proc.pid, signal.SIGKILL))
                else:
                    pause = rng.uniform(0.5, 3.0)
                    what = f'SIGSTOP {name} for {pause:.1f} s at +{at:.2f} s'

                    def stop_and_go():
                        os.killpg(proc.pid, signal.SIGSTOP)
                        time.sleep(pause)
                        os.killpg(proc.pid, signal.SIGCONT)
                    _when_ticking(procs, at, stop_and_go)
        if fault == 'foreign wrench':
            stop_foreign = _foreign(lease.domain_id)
        try:
            r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=duration, json_out=None,
                                progress=False, domain_id=lease.domain_id, record=path,
                                isolated=isolated, timeout=120, on_started=on_started)
            ok = r['status'] == 'ok'
            published = r['published']
            reported = 'ok' if ok else 'degraded: ' + '; '.join(r['problems'])
            if r.get('foreign_publishers'):
                reported += f' (foreign publishers named: {r["foreign_publishers"]})'
        except graph.GraphInterrupted:
            raise KeyboardInterrupt from None  # Ctrl-C ends the chaos run, not one run
        except graph.GraphError as exc:
            ok, reported = False, f'failed: {exc}'
        finally:
            if stop_foreign is not None:
                stop_foreign()
    if fault == 'flip a byte' and path.exists():
        before = bag.check(path).messages
        data = bytearray(path.read_bytes())
        pos = rng.randrange(len(data))
        data[pos] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(data))
        what = f'flip a bit of byte {pos} of {len(data)}'
    good, why = _verdict(fault, reported, ok, path, published, before)
    mode = 'isolated' if isolated else 'composed'
    print(f'{i:2d} {mode:8s} {what:42s} | {reported[:110]:110s} | '
          f'{"CONSISTENT" if good else "INCONSISTENT"}: {why}', flush=True)
    return good


def main() -> int:
    """Run the chaos runs; return 0 if every run was consistent, 1 if not, 130 if stopped."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=20)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--duration', type=float, default=4.0, help='sim seconds a run')
    args = ap.parse_args()
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory(prefix='uam-chaos-') as tmp:
        try:
            results = [one_run(i, rng, args.duration, Path(tmp)) for i in range(args.runs)]
        except KeyboardInterrupt:
            print('chaos: interrupted', file=sys.stderr)
            return 130
    bad = results.count(False)
    print(f'{len(results) - bad} of {len(results)} runs consistent')
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
