"""`uam run`: the four node processes of one run, their environment, progress and metrics.

Each node runs as its colcon-installed executable (ros_ws/install/<pkg>/lib/<pkg>/<exe>) with
the same ``--params-file`` list as batch mode, in its own process group, with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of its own (DESIGN.md section 4:
the given one if set, else a free one, held by a lock file for the run). The sim node
reports progress on stdout (``@progress t duration wall``) and writes the trajectory it
integrated to an .npz (``trace_file``) when it ends; the metrics are computed from that file
with uam_core.metrics, exactly as ``Simulation.result`` does for a batch run. So the
orchestrator needs no rclpy and no subscription that could miss a message.

The run ends when the sim node exits; the other nodes then get SIGINT (SIGTERM, then
SIGKILL after a timeout). A node that exits early, or a sim node that fails (a lockstep
timeout names the silent node), ends the run with :class:`GraphError` naming the node.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Iterable

import numpy as np

from uam_core import params as params_mod

from .argtypes import positive

ROOT = Path(__file__).resolve().parents[3]
DEFAULT_CONFIG = ROOT / 'config'
DEFAULT_INSTALL = ROOT / 'ros_ws' / 'install'
VENV = ROOT / '.venv'

SIM, CLIK, QUAD, ARM, RECORDER = params_mod.NODE_NAMES
NODES = (SIM, CLIK, QUAD, ARM)
EXECUTABLES = {SIM: ('uam_sim_node', 'sim_node'), CLIK: ('uam_clik_node', 'clik_node'),
               QUAD: ('uam_control_node', 'quad_controller'),
               ARM: ('uam_control_node', 'arm_controller')}
STOP_TIMEOUT = 5.0  # s after SIGINT before SIGTERM, and again before SIGKILL


class GraphError(RuntimeError):
    """The run failed; one line, naming the node (``.node``) where known."""

    def __init__(self, message: str, node: str | None = None, log_dir: str | None = None,
                 code: int = 1):
        super().__init__(message)
        self.node = node
        self.log_dir = log_dir
        self.code = code  # exit code of `uam run`: 1 a node failed, 2 bad input


class GraphInterrupted(GraphError):
    """Ctrl-C (or SIGTERM) stopped the run."""


# ---------------------------------------------------------------------------------------
# Environment

class DomainLease:
    """A ROS_DOMAIN_ID held for the lifetime of this object (a lock file per id)."""

    LOCK_DIR = Path(tempfile.gettempdir()) / 'uam-domain-locks'

    def __init__(self, domain_id: int, fd=None):
        self.domain_id = domain_id
        self._fd = fd

    def close(self) -> None:
        if self._fd is not None:
            self._fd.close()
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def allocate_domain_id(low: int = 1, high: int = 100) -> DomainLease:
    """A domain id no other user of this function on this machine holds.

    Candidates in random order; each is claimed with a non-blocking flock on
    /tmp/uam-domain-locks/<id>.lock, released when the lease is closed or the process ends.
    0 (every stray ROS process's default) is never used.
    """
    DomainLease.LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(range(low, high + 1))
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    for i in ids:
        fd = open(DomainLease.LOCK_DIR / f'{i}.lock', 'w')
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fd.close()
            continue
        fd.write(f'{os.getpid()}\n')
        fd.flush()
        return DomainLease(i, fd)
    raise GraphError(f'no free ROS_DOMAIN_ID in {low}..{high} (all locked in '
                     f'{DomainLease.LOCK_DIR})')


def _read_dsv(prefix: Path, dsv: Path, env: dict, seen: set) -> None:
    if dsv in seen or not dsv.is_file():
        return
    seen.add(dsv)
    for line in dsv.read_text().splitlines():
        parts = line.strip().split(';')
        if len(parts) < 2:
            continue
        kind, var = parts[0], parts[1]
        value = parts[2] if len(parts) > 2 else ''
        if kind == 'source':
            if var.endswith('.dsv'):
                _read_dsv(prefix, (prefix / var).resolve(), env, seen)
            continue
        path = value if os.path.isabs(value) else str(prefix / value) if value else str(prefix)
        if kind in ('prepend-non-duplicate', 'prepend-non-duplicate-if-exists'):
            if kind.endswith('if-exists') and not os.path.exists(path):
                continue
            items = [x for x in env.get(var, '').split(os.pathsep) if x and x != path]
            env[var] = os.pathsep.join([path] + items)
        elif kind == 'set-if-unset' and var not in env:
            env[var] = value


def node_environment(domain_id: int | str, install: Path = DEFAULT_INSTALL,
                     base: dict | None = None) -> dict:
    """The environment of a node process: what scripts/env.sh gives, plus isolation."""
    env = dict(os.environ if base is None else base)
    for pkg in sorted({p for p, _ in EXECUTABLES.values()} | {'uam_core', 'uam_tools'}):
        prefix = install / pkg
        _read_dsv(prefix, prefix / 'share' / pkg / 'package.dsv', env, set())
    ament = [x for x in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if x]
    if str(VENV) not in ament:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(ament + [str(VENV)])
    path = env.get('PATH', '').split(os.pathsep)
    if str(VENV / 'bin') not in path:
        env['PATH'] = os.pathsep.join([str(VENV / 'bin')] + path)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # DESIGN.md section 4: a hard rule
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env.setdefault('UAM_SCHED', 'batch')  # see ros_io._scheduling
    return env


def executable(node: str, install: Path = DEFAULT_INSTALL) -> Path:
    pkg, exe = EXECUTABLES[node]
    path = install / pkg / 'lib' / pkg / exe
    if not os.access(path, os.X_OK):
        raise GraphError(f'{node}: executable {path} not found (run scripts/setup.sh)', node)
    return path


# ---------------------------------------------------------------------------------------
# Processes

def _describe_exit(rc: int) -> str:
    if rc < 0:
        try:
            return f'killed by {signal.Signals(-rc).name}'
        except ValueError:
            return f'killed by signal {-rc}'
    return f'exit code {rc}'


def _last_line(path: Path) -> str:
    """The last meaningful line a node wrote (its one-line error when it failed)."""
    try:
        lines = [ln.strip() for ln in path.read_text(errors='replace').splitlines()]
    except OSError:
        return ''
    # (the counts line every node prints at exit is not an error)
    lines = [ln for ln in lines if ln and not ln.startswith('@progress')
             and ': published {' not in ln]
    for ln in reversed(lines):
        if 'Traceback' in ln:
            break
        return ln
    return lines[-1] if lines else ''


class NodeProcess:
    def __init__(self, name: str, argv: list[str], env: dict, log_dir: Path,
                 pipe_stdout: bool = False):
        self.name = name
        self.log = log_dir / f'{name}.log'
        self._log_fd = open(self.log, 'wb')
        self.popen = subprocess.Popen(
            argv, env=env, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipe_stdout else self._log_fd, stderr=self._log_fd,
            start_new_session=True)  # its own process group: signals go to it alone

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self):
        return self.popen.poll()

    def signal(self, sig) -> None:
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = STOP_TIMEOUT) -> int:
        """SIGINT to the group, then SIGTERM, then SIGKILL; returns the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.popen.poll() is not None:
                break
            self.signal(sig)
            self.signal(signal.SIGCONT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                continue
        rc = self.popen.wait()
        self._close()
        return rc

    def _close(self) -> None:
        if not self._log_fd.closed:
            self._log_fd.close()
        if self.popen.stdout is not None:
            self.popen.stdout.close()


def _param_arg(key: str, value) -> list[str]:
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, float):
        text = repr(value)
    elif isinstance(value, (list, tuple)):
        text = '[' + ', '.join(repr(float(v)) if isinstance(v, (int, float)) else
                               json.dumps(v) for v in value) + ']'
    else:
        text = str(value)
    return ['-p', f'{key}:={text}']


def _check_inputs(files, duration, outputs: dict, record) -> None:
    """What can be checked before a node starts: each file as a whole (unreadable, not
    UTF-8, not YAML, a key twice, a section for a node that does not exist: rcl's parser
    would say less), the duration against one control period, and that the output files
    can be written (rather than fail after the run). Bad values are left to the nodes,
    which name node, key, value and file."""
    for f in files:
        params_mod.read_yaml_params(f)
    try:
        p = params_mod.load(files, node_name=SIM, strict_unknown=False)
    except params_mod.ParamError:
        p = None  # the nodes say what
    tc = 1.0 / p['rates.control'] if p else 0.0
    if duration is not None and duration < tc:
        raise params_mod.ParamError(f'--duration {duration}: shorter than one control period '
                                    f'({tc} s)')
    from .runs import check_output_paths
    try:
        check_output_paths(outputs, record)
    except ValueError as exc:
        raise params_mod.ParamError(str(exc)) from None


def _files(config_dir, scenario, controller, extra_params) -> list[Path]:
    """The run's params files: the config's, then the extra ones (a list of paths) last."""
    return [*params_mod.config_files(config_dir, scenario, controller),
            *(Path(f) for f in extra_params or ())]


# ---------------------------------------------------------------------------------------
# Metrics from the trace the sim node wrote

def load_trace(path) -> dict:
    """An .npz the sim node (or the CLIK node) wrote, as a dict of arrays (+ meta)."""
    with np.load(path) as d:
        out = {k: d[k] for k in d.files}
    for key in ('meta', 'inputs'):
        if key in out:
            out[key] = json.loads(str(out[key]))
    return out


def _by_tick(n: int, part: dict | None, key: str, width: int) -> np.ndarray:
    """A node's per-tick column placed on the sim node's ticks (NaN where it has none)."""
    out = np.full((n, width), np.nan)
    if part is None or key not in part or len(part['k']) == 0:
        return out
    ks = part['k'].astype(int)
    inside = (ks >= 0) & (ks < n)
    out[ks[inside]] = np.asarray(part[key], dtype=float).reshape(len(ks), width)[inside]
    return out


def run_data(p: dict, trace: dict, clik: dict, quad: dict | None = None,
             arm: dict | None = None):
    """The run as a uam_tools.runs.RunData (what batch mode gives: CSV, plots, metrics).

    trace: the sim node's (state at each tick, applied inputs); clik: the CLIK node's
    (kappa_d and zeta_r of each tick, exactly as computed); quad, arm: the controllers'
    (K1, K2 of each loop). Ticks a node did not compute (real-time mode can skip some)
    hold NaN.
    """
    from uam_core.kinematics import Kinematics
    from uam_core.model import PhysicalParams, UamModel

    from .runs import RunData

    kin = Kinematics(UamModel(PhysicalParams.from_params(p)))
    q = trace['q']
    n = len(q)
    ee_pos, ee_rot = np.zeros((n, 3)), np.zeros((n, 3, 3))
    for i in range(n):
        ee_pos[i], ee_rot[i] = kin.ee_pose(q[i])
    gains = np.hstack((_by_tick(n, quad, 'gains', 8), _by_tick(n, arm, 'gains', 4)))
    # the same columns as uam_tools.runs.from_simulation gives for a batch run
    return RunData(p['scenario.name'], p['control.law'], trace['t'], ee_pos, ee_rot,
                   _by_tick(n, clik, 'kappa_d', 6), trace['wrench_cmd'], trace['effort'],
                   {'q': q, 'v': trace['v'], 'zeta_r': _by_tick(n, clik, 'zeta_r', 6),
                    'wrench_applied': trace['wrench'], 'rotor_speeds': trace['rotor_speeds'],
                    'gains': gains})


def trace_metrics(trace: dict, p: dict, clik: dict, run=None) -> dict:
    """The keys of ``uam_core.schedule.Simulation.result``, computed the same way.

    Ticks without kappa_d are left out of the tracking errors and counted in
    'kappa_d_missing'.
    """
    from uam_core.schedule import run_result

    run = run_data(p, trace, clik) if run is None else run
    meta = trace['meta']
    n = len(run.t)
    kd = run.kappa_d
    have = np.isfinite(kd).all(axis=1) if n else np.zeros(0, dtype=bool)
    out, _, _ = run_result(p, kd[have], run.ee_pos[have], run.ee_rot[have],
                           trace['wrench_cmd'], trace['effort'],
                           meta['sim_time'], meta['steps'], meta['wall_time'])
    out['mode'] = 'graph-lockstep' if meta['lockstep'] else 'graph-realtime'
    out['startup_time'] = meta['startup_time']
    out['rejected_commands'] = {'wrench': meta['rejected_wrench'],
                                'effort': meta['rejected_effort']}
    if n - int(have.sum()):
        out['kappa_d_missing'] = int(n - have.sum())
    if not meta['lockstep']:
        out['failsafe_ticks'] = meta['failsafe_ticks']
        out['command_latency_ms'] = {k[len('latency_'):-3]: v for k, v in meta.items()
                                     if k.startswith('latency_') and k.endswith('_ms')}
        out['command_latency_ms']['samples'] = meta.get('latency_samples', 0)
        out['control_period_ms'] = meta['tc'] * 1e3
    return out


# ---------------------------------------------------------------------------------------
# The run

class _Progress:
    """Reads the sim node's stdout; renders sim time and real-time factor on stderr."""

    def __init__(self, stream, show: bool):
        self.t = 0.0
        self.duration = 0.0
        self.wall = 0.0
        self.show = show
        self.tty = sys.stderr.isatty()
        self._last_print = 0.0
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for raw in iter(stream.readline, b''):
            parts = raw.decode(errors='replace').split()
            if len(parts) == 4 and parts[0] == '@progress':
                try:
                    self.t, self.duration, self.wall = map(float, parts[1:])
                except ValueError:
                    continue
                self._render()

    def _render(self, final: bool = False) -> None:
        if not self.show or self.t <= 0.0:
            return
        rtf = self.t / self.wall if self.wall > 0 else 0.0
        line = (f'uam run: t = {self.t:7.2f} / {self.duration:.2f} s   '
                f'real-time factor {rtf:5.2f}')
        now = time.monotonic()
        if self.tty:
            sys.stderr.write('\r' + line + ('\n' if final else ''))
            sys.stderr.flush()
        elif final or now - self._last_print > 5.0:
            self._last_print = now
            print(line, file=sys.stderr, flush=True)

    def finish(self) -> None:
        self._thread.join(timeout=1.0)
        if self.show and self.t > 0:
            self._render(final=True)


def run_graph(config_dir=DEFAULT_CONFIG, scenario: str = 'nominal', controller: str = 'stwca',
              duration: float | None = None, json_out: bool = False, lockstep: bool = True,
              extra_params=None, progress: bool = True, *, node_params: dict | None = None,
              trace_file: str | os.PathLike | None = None, domain_id: int | None = None,
              timeout: float | None = None, log_dir: str | os.PathLike | None = None,
              install: str | os.PathLike = DEFAULT_INSTALL, timing: bool = False,
              on_started=None, nodes: Iterable[str] = NODES, plant: str | None = None,
              csv_out: str | os.PathLike | None = None, keep_run: dict | None = None,
              record: str | os.PathLike | None = None) -> dict:
    """Run the four-node graph once and return its metrics (the keys of ``uam batch``).

    extra_params: params files after the standard four, for every
    node. node_params: {node: {key: value}} given to one node with -p (e.g. the sim node's
    ``command_timeout``, ``real_time_factor``). json_out: print the metrics as one JSON
    object on stdout (False: a short table; None: print nothing). Progress goes to stderr.
    timeout: wall seconds for the whole run (None: no limit; the sim node's own timeouts
    still apply).
    on_started(procs: {name: NodeProcess}, domain_id): called once the nodes are started
    (tests use it to disturb a run). timing: each node writes per-tick wall times;
    the result then has 'timing_files'. nodes: the nodes to start (the sim node always; a
    test may stand in for another one).
    domain_id: None = $ROS_DOMAIN_ID if set, else a free one (see allocate_domain_id).
    plant: override scenario.plant (multibody or paper). csv_out: write the time series as
    `uam batch` does (uam_tools.runs.write_csv). keep_run: a dict that receives the run's
    RunData under 'run' (for plots). record: an MCAP file; the recorder node starts first,
    the sim waits for it too, and the result gets 'bag', 'recorded' and 'published' (per
    topic: what is in the file and what the nodes sent).

    Raises GraphError (naming the node) if a node fails, GraphInterrupted on Ctrl-C.
    """
    install = Path(install)
    nodes = [n for n in NODES if n in set(nodes) | {SIM}]
    own_dir = log_dir is None
    run_dir = Path(tempfile.mkdtemp(prefix='uam-run-')) if own_dir else Path(log_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    lease = None
    procs: dict[str, NodeProcess] = {}
    ok = False
    try:
        files = _files(config_dir, scenario, controller, extra_params)
        _check_inputs(files, duration, {'--out': csv_out, '--trace': trace_file}, record)
        env_domain = os.environ.get('ROS_DOMAIN_ID', '').strip()
        if domain_id is None and env_domain:
            domain_id = int(env_domain)
        if domain_id is None:
            lease = allocate_domain_id()
            domain_id = lease.domain_id
        env = node_environment(domain_id, install)
        trace = Path(trace_file).resolve() if trace_file else run_dir / 'trace.npz'
        trace.parent.mkdir(parents=True, exist_ok=True)
        part = {n: trace.with_name(f'{trace.stem}_{tag}.npz')
                for n, tag in ((CLIK, 'clik'), (QUAD, 'quad'), (ARM, 'arm'))}
        for f in (trace, *part.values()):
            if f.exists():
                f.unlink()
        per_node = {n: dict((node_params or {}).get(n, {})) for n in NODES}
        unknown = set(node_params or {}) - set(NODES)
        if unknown:
            raise GraphError(f'node_params: unknown node {", ".join(sorted(unknown))}')
        sim = per_node[SIM]
        sim.setdefault('lockstep', bool(lockstep))
        sim['trace_file'] = str(trace)
        for n, f in part.items():
            per_node[n]['trace_file'] = str(f)
        if plant is not None:
            sim['scenario.plant'] = plant
        sim.setdefault('progress_period', 0.25)
        if duration is not None:
            sim['scenario.duration'] = float(duration)
        timing_files = {}
        if timing:
            for n in nodes:
                timing_files[n] = str(run_dir / f'timing_{n}.npz')
                per_node[n]['timing_file'] = timing_files[n]
        base_args = ['--ros-args']
        for f in files:
            base_args += ['--params-file', str(f)]
        wall0 = time.monotonic()
        if record is not None:
            record = Path(record)
            p_rec = params_mod.load(files, node_name=SIM, strict_unknown=False)
            if plant is not None:
                p_rec['scenario.plant'] = plant
            procs[RECORDER] = start_recorder(record, p_rec, env, run_dir, install,
                                             gate=recorder_gate(nodes))
            sim['expected_nodes'] = list(sim.get('expected_nodes', nodes[1:])) + [RECORDER]
        for name in nodes:
            argv = [str(executable(name, install))] + base_args
            for key, value in per_node[name].items():
                argv += _param_arg(key, value)
            procs[name] = NodeProcess(name, argv, env, run_dir, pipe_stdout=(name == SIM))
        prog = _Progress(procs[SIM].popen.stdout, progress)
        if on_started is not None:
            on_started(procs, domain_id)
        _monitor(procs, prog, wall0, timeout, run_dir)
        rc = procs[SIM].poll()
        prog.finish()
        if rc != 0:
            line = _last_line(procs[SIM].log)
            raise GraphError(line or f'{SIM} failed ({_describe_exit(rc)})',
                             _culprit(line), str(run_dir))
        # The graph first, the recorder last: it drains what is still in flight.
        _stop_all({n: pr for n, pr in procs.items() if n != RECORDER})
        _stop_all(procs)
        if not trace.exists():
            raise GraphError(f'{SIM}: finished but wrote no trace ({trace})', SIM, str(run_dir))
        p = params_mod.load(files, node_name=SIM, strict_unknown=False)
        if plant is not None:
            p['scenario.plant'] = plant
        parts = {}
        for n, f in part.items():
            if f.exists():
                parts[n] = load_trace(f)
            elif n in procs:
                raise GraphError(f'{n}: wrote no trace ({f})', n, str(run_dir))
        sim_trace = load_trace(trace)
        if CLIK not in parts:
            parts[CLIK] = {'k': np.zeros(0, dtype=int), 'kappa_d': np.zeros((0, 6)),
                           'zeta_r': np.zeros((0, 6))}
        run = run_data(p, sim_trace, parts[CLIK], parts.get(QUAD), parts.get(ARM))
        result = trace_metrics(sim_trace, p, parts[CLIK], run)
        skipped = {n: part['inputs'] for n, part in parts.items()
                   if any(part.get('inputs', {}).values())}
        if skipped:  # ticks a node did not compute (real-time mode drops overtaken ones)
            result['skipped_inputs'] = skipped
        if keep_run is not None:
            keep_run['run'] = run
        if csv_out:
            from .runs import write_csv
            result['time_series'] = str(write_csv(run, csv_out))
        if record is not None:
            result['bag'] = str(record)
            result['recorded'] = _logged_json(procs[RECORDER].log, 'recorder: counts ')
            result['published'] = published_counts(procs, run_dir)
        result['total_wall_time'] = time.monotonic() - wall0
        result['domain_id'] = int(domain_id)
        if trace_file:
            result['trace_file'] = str(trace)
        if timing:
            result['timing_files'] = timing_files
        ok = True
    except KeyboardInterrupt:
        raise GraphInterrupted('interrupted', None, str(run_dir)) from None
    except params_mod.ParamError as exc:
        raise GraphError(str(exc), code=2) from None
    except OSError as exc:
        where = f'{exc.filename}: ' if getattr(exc, 'filename', None) else ''
        raise GraphError(f'{where}{exc.strerror or exc}', None, str(run_dir), code=2) from None
    finally:
        _stop_all(procs)
        if lease is not None:
            lease.close()
        if own_dir and ok and not timing:
            shutil.rmtree(run_dir, ignore_errors=True)
    _print_result(result, json_out)
    return result




def recorder_gate(nodes) -> list[str]:
    """Publishers the recorder must have matched before it lets the sim start."""
    from .topics import (TOPIC_CLOCK, TOPIC_CMD_EFFORT, TOPIC_CMD_WRENCH, TOPIC_DIAGNOSTICS,
                         TOPIC_DISTURBANCE, TOPIC_EE_DESIRED, TOPIC_EE_POSE, TOPIC_REF_ARM,
                         TOPIC_REF_BASE, TOPIC_ROTORS)
    gate = {TOPIC_CLOCK: 1, TOPIC_EE_POSE: 1, TOPIC_ROTORS: 1, TOPIC_DISTURBANCE: 1}
    if CLIK in nodes:
        gate.update({TOPIC_REF_BASE: 1, TOPIC_REF_ARM: 1, TOPIC_EE_DESIRED: 1})
    if QUAD in nodes:
        gate[TOPIC_CMD_WRENCH] = 1
    if ARM in nodes:
        gate[TOPIC_CMD_EFFORT] = 1
    gate[TOPIC_DIAGNOSTICS] = 1 + (QUAD in nodes) + (ARM in nodes)
    return [f'{t}={n}' for t, n in gate.items()]


def start_recorder(path: Path, p: dict, env: dict, run_dir: Path, install: Path,
                   timeout: float = 30.0, gate=()) -> 'NodeProcess':
    """The recorder node, subscribed to every topic before anything publishes."""
    from .batch_bag import run_metadata
    exe = install / 'uam_tools' / 'lib' / 'uam_tools' / 'recorder'
    if not os.access(exe, os.X_OK):
        raise GraphError(f'{RECORDER}: executable {exe} not found (run scripts/setup.sh)',
                         RECORDER)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = run_dir / 'recorder_metadata.json'
    meta.write_text(json.dumps(run_metadata(p, 'graph')))
    argv = [str(exe), '--ros-args', '-p', f'output:={path.resolve()}',
            '-p', f'metadata_file:={meta}']
    if gate:
        argv += ['-p', 'gate:=[' + ', '.join(f"'{g}'" for g in gate) + ']']
    proc = NodeProcess(RECORDER, argv, env, run_dir)
    deadline = time.monotonic() + timeout
    try:
        while 'recorder: ready' not in proc.log.read_text(errors='replace'):
            if proc.poll() is not None:
                raise GraphError(_last_line(proc.log) or f'{RECORDER} failed to start',
                                 RECORDER, str(run_dir))
            if time.monotonic() > deadline:
                raise GraphError(f'{RECORDER}: not ready after {timeout:g} s', RECORDER,
                                 str(run_dir))
            time.sleep(0.05)
    except BaseException:
        proc.stop()  # its own session: nothing else would stop it
        raise
    return proc


def _logged_json(log: Path, prefix: str) -> dict:
    for line in reversed(log.read_text(errors='replace').splitlines()):
        if prefix in line:
            try:
                return json.loads(line.split(prefix, 1)[1])
            except json.JSONDecodeError:  # a line cut by a kill
                continue
    return {}


def published_counts(procs: dict, run_dir: Path) -> dict:
    """Messages per topic that the graph's nodes report having published."""
    total: dict[str, int] = {}
    for name in NODES:
        if name in procs:
            for topic, n in _logged_json(procs[name].log, f'{name}: published ').items():
                total[topic] = total.get(topic, 0) + n
    return total


def _culprit(line: str) -> str | None:
    """The node a sim error line names first (the one that failed to answer)."""
    hits = [(line.find(n), n) for n in (CLIK, QUAD, ARM) if n in line]
    return min(hits)[1] if hits else SIM


def _monitor(procs: dict, prog: _Progress, wall0: float, timeout, run_dir: Path) -> None:
    sim = procs[SIM]
    while sim.poll() is None:
        for name, proc in procs.items():
            if name == SIM:
                continue
            rc = proc.poll()
            if rc is not None:
                line = _last_line(proc.log)
                detail = f': {line}' if line and rc > 0 else ''
                raise GraphError(f'{name} stopped ({_describe_exit(rc)}) at sim '
                                 f't={prog.t:.3f} s{detail}', name, str(run_dir))
        if timeout is not None and time.monotonic() - wall0 > timeout:
            raise GraphError(f'run timed out after {timeout:g} s (sim t={prog.t:.3f} s)', None,
                             str(run_dir))
        time.sleep(0.02)


def _stop_all(procs: dict) -> None:
    """SIGINT every node at once, then SIGTERM / SIGKILL the ones still running.

    A Ctrl-C meanwhile skips to the next signal instead of leaving processes behind; it is
    raised again once all are gone.
    """
    interrupted = False
    level = 0
    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
    while level < len(sigs):
        live = [p for p in procs.values() if p.poll() is None]
        if not live:
            break
        try:
            for p in live:
                p.signal(sigs[level])
                p.signal(signal.SIGCONT)  # a stopped process handles nothing until continued
            deadline = time.monotonic() + STOP_TIMEOUT
            while time.monotonic() < deadline and any(p.poll() is None for p in live):
                time.sleep(0.02)
        except KeyboardInterrupt:
            interrupted = True
        level += 1
    for p in procs.values():
        if p.poll() is None:  # only after SIGKILL and a second Ctrl-C
            try:
                p.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
        if p.poll() is not None:
            p._close()
    if interrupted:
        raise KeyboardInterrupt


def _print_result(result: dict, json_out: bool | None) -> None:
    if json_out is None:
        return
    if json_out:
        print(json.dumps(result), flush=True)
        return
    from .cli import format_metrics  # the same layout as `uam batch`

    r = result
    lines = [format_metrics(r) + f'  ({r["mode"]}, start-up {r["startup_time"]:.2f} s)']
    rej = r['rejected_commands']
    if rej['wrench'] or rej['effort']:
        lines.append(f'  rejected commands: wrench {rej["wrench"]}, effort {rej["effort"]}')
    for node, c in r.get('skipped_inputs', {}).items():
        lines.append(f'  {node} skipped inputs: {c["dropped_ticks"]} ticks overtaken, '
                     f'{c["off_grid"]} messages off the tick grid, {c["malformed"]} malformed')
    lat = r.get('command_latency_ms')
    if lat and lat.get('samples'):
        lines.append(f'  command latency {lat["mean"]:.3f} ms mean, {lat["p95"]:.3f} ms p95, '
                     f'jitter {lat["jitter"]:.3f} ms; failsafe ticks {r["failsafe_ticks"]}')
        # latency is wall time; a control period lasts tc / (real-time factor) of it
        wall_period = r['control_period_ms'] / max(r['real_time_factor'], 1e-9)
        late = lat['mean'] / wall_period
        if late > 0.5:  # the commands the plant holds are this many ticks old
            lines.append(f'  warning: commands arrive {late:.1f} control periods after their '
                         f'state on average; the graph does not keep up at this real-time '
                         f'factor and control rate (lower --rtf or rates.control)')
    if 'time_series' in r:
        lines.append(f'  time series: {r["time_series"]}')
    if 'bag' in r:
        lost = {t: n - r['recorded'].get(t, 0) for t, n in r['published'].items()
                if n != r['recorded'].get(t, 0)}
        lines.append(f'  recorded: {r["bag"]} ({sum(r["recorded"].values())} messages'
                     + (f'; MISSING {lost})' if lost else ', all that was published)'))
    print('\n'.join(lines), flush=True)


# ---------------------------------------------------------------------------------------
# Command line

def add_run_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of `uam run`: those of `uam batch` plus the graph's own."""
    parser.add_argument('--scenario', default='nominal',
                        help='scenario file in config/scenarios (default: nominal)')
    parser.add_argument('--controller', default='stwca',
                        help='controller file in config/controllers (default: stwca)')
    _common_arguments(parser)
    parser.add_argument('--json', action='store_true',
                        help='print the metrics as one JSON object')
    parser.add_argument('--out', default=None, metavar='CSV',
                        help='time-series CSV (default runs/graph-<scenario>-<controller>.csv)')
    parser.add_argument('--record', default=None, metavar='FILE.mcap',
                        help='the MCAP file of the run (default: a new file under runs/)')
    parser.add_argument('--no-record', action='store_true', help='do not record the run')
    return parser


def default_bag(scenario: str, controller: str) -> Path:
    """runs/<scenario>-<controller>-<UTC time>.mcap, never an existing file."""
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    path = Path('runs') / f'{scenario}-{controller}-{stamp}.mcap'
    n = 1
    while path.exists():
        n += 1
        path = Path('runs') / f'{scenario}-{controller}-{stamp}-{n}.mcap'
    return path


def _common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--config', default=None, metavar='DIR',
                        help='config folder (default: the checkout\'s config/)')
    parser.add_argument('--duration', type=positive, default=None,
                        help='simulated seconds (default: scenario.duration)')
    parser.add_argument('--plant', choices=('multibody', 'paper'), default=None,
                        help='override the plant')
    parser.add_argument('--params-file', action='append', default=[], metavar='YAML',
                        help='extra parameter file applied last, for every node (repeatable)')
    parser.add_argument('--realtime', action='store_true',
                        help='real-time mode: the plant paced on the wall clock, latest '
                             'commands held (default: lockstep, deterministic)')
    parser.add_argument('--rtf', type=positive, default=None, metavar='X',
                        help='real-time mode: target real-time factor (default 1.0)')
    parser.add_argument('--command-timeout', type=positive, default=None, metavar='S',
                        help="lockstep: wall seconds to wait for a tick's commands (default 10)")
    parser.add_argument('--trace', default=None, metavar='FILE.npz',
                        help='keep the trajectory the plant integrated in this file')
    parser.add_argument('--log-dir', default=None, metavar='DIR',
                        help='keep the node logs here (default: a temporary folder, removed '
                             'after a successful run)')
    parser.add_argument('--no-progress', action='store_true', help='no progress on stderr')


def _run_kwargs(args) -> dict:
    sim = {}
    if getattr(args, 'rtf', None) is not None:
        sim['real_time_factor'] = float(args.rtf)
    if getattr(args, 'command_timeout', None) is not None:
        sim['command_timeout'] = float(args.command_timeout)
    return dict(duration=args.duration, lockstep=not getattr(args, 'realtime', False),
                extra_params=list(getattr(args, 'params_file', None) or []) or None,
                progress=not getattr(args, 'no_progress', False), node_params={SIM: sim},
                plant=getattr(args, 'plant', None))


def _config_dir(args) -> Path:
    if getattr(args, 'config', None):
        return Path(args.config)
    for d in (Path.cwd(), *Path.cwd().parents):
        if (d / 'config' / 'uam.yaml').is_file():
            return d / 'config'
    return DEFAULT_CONFIG


class _Signals:
    """Ctrl-C and SIGTERM raise KeyboardInterrupt while a command runs (also when started
    where SIGINT was ignored, as for a background job of a script), or call `handler`
    (signum, frame) instead; restored afterwards."""

    def __init__(self, handler=None):
        self.handler = handler or self._stop

    def __enter__(self):
        self.main = threading.current_thread() is threading.main_thread()
        if self.main:
            self.previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
            for s in self.previous:
                signal.signal(s, self.handler)
        return self

    @staticmethod
    def _stop(signum, frame):
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self.main:
            for s, handler in self.previous.items():
                signal.signal(s, handler)


def _fail(exc: GraphError) -> int:
    where = f' (logs: {exc.log_dir})' if exc.log_dir else ''
    print(f'uam run: {exc}{where}', file=sys.stderr)
    return exc.code


def main_run(args: argparse.Namespace) -> int:
    """`uam run`: exit 0 on success, 1 if a node failed, 2 on bad input, 130 on Ctrl-C."""
    out = getattr(args, 'out', None) or (Path('runs') /
                                         f'graph-{args.scenario}-{args.controller}.csv')
    if getattr(args, 'record', None) and getattr(args, 'no_record', False):
        print('uam run: --record and --no-record contradict each other', file=sys.stderr)
        return 2
    if getattr(args, 'rtf', None) is not None and not getattr(args, 'realtime', False):
        print('uam run: --rtf applies to --realtime runs only', file=sys.stderr)
        return 2
    record = None
    if not getattr(args, 'no_record', False):
        record = Path(args.record) if getattr(args, 'record', None) else default_bag(
            args.scenario, args.controller)
    if record is not None and record.exists():
        print(f'uam run: {record}: file exists; refusing to overwrite it', file=sys.stderr)
        return 2
    try:
        with _Signals():
            run_graph(_config_dir(args), args.scenario, args.controller,
                      json_out=bool(getattr(args, 'json', False)),
                      trace_file=getattr(args, 'trace', None),
                      log_dir=getattr(args, 'log_dir', None), csv_out=out, record=record,
                      **_run_kwargs(args))
    except (GraphInterrupted, KeyboardInterrupt):
        print('uam run: interrupted; all nodes stopped', file=sys.stderr)
        return 130
    except GraphError as exc:
        return _fail(exc)
    return 0


def main_paper(args: argparse.Namespace) -> int:
    """`uam paper` on the node graph: the 3 scenarios x 2 controllers, each a recorded
    `uam run`. The table, metrics.json and figures are made from the six MCAP files by the
    offline analysis (as `uam analyze` / `uam plot` would), beside each run's CSV."""
    from .analysis import AnalysisError, read_run
    from .bag import BagError
    from .cli import CONTROLLERS, SCENARIOS, write_paper_outputs
    from .runs import write_csv

    out = Path(getattr(args, 'out', None) or 'out/paper')
    out.mkdir(parents=True, exist_ok=True)
    runs, metrics = [], []
    start = time.monotonic()
    kwargs = _run_kwargs(args)
    try:
        with _Signals():
            for scen in SCENARIOS:
                for ctrl in CONTROLLERS:
                    if kwargs['progress']:
                        print(f'uam paper: {scen}/{ctrl} on the node graph', file=sys.stderr)
                    keep: dict = {}
                    bag_path = out / f'{scen}-{ctrl}.mcap'
                    m = run_graph(_config_dir(args), scen, ctrl, json_out=None,
                                  keep_run=keep, record=bag_path, **kwargs)
                    write_csv(keep['run'], out / f'{scen}-{ctrl}.csv')
                    run = read_run(bag_path)
                    runs.append(run)
                    # metrics from the file; timing and recording counts from the run
                    mm = run.metrics()
                    mm.update({k: m[k] for k in ('plant', 'wall_time', 'steps_per_second',
                                                 'real_time_factor', 'bag', 'recorded',
                                                 'published') if k in m})
                    metrics.append(mm)
    except (GraphInterrupted, KeyboardInterrupt):
        print('uam paper: interrupted; all nodes stopped', file=sys.stderr)
        return 130
    except GraphError as exc:
        return _fail(exc)
    except (AnalysisError, BagError) as exc:
        print(f'uam paper: {exc}', file=sys.stderr)
        return 1
    write_paper_outputs(runs, metrics, out, f'table, six bags and time series in {out}/ '
                        f'(node graph, {time.monotonic() - start:.1f} s)')
    return 0


def main(argv: Iterable[str] | None = None) -> int:
    """Stand-alone entry (python -m uam_tools.graph ...), the same as `uam run`."""
    parser = add_run_arguments(argparse.ArgumentParser(
        prog='uam run', description='Run the ROS 2 node graph (four processes) once.'))
    return main_run(parser.parse_args(None if argv is None else list(argv)))


if __name__ == '__main__':
    raise SystemExit(main())
