"""`uam run`: one run of the node graph, its processes, progress and metrics.

By default the four nodes run composed in one process (``uam_container``, uam_runtime's
component container: one executor, messages between the nodes by direct call); with
``isolated`` each node is a process of its own. Either way every node gets the same
``--params-file`` list as batch mode, plus a file of the run's own settings with a section
per node (``-p`` would reach every node of a composed process). The recorder is always a
process of its own. The sim node reports progress on stdout (``@progress t duration wall``)
and writes the trajectory it integrated to an .npz (``trace_file``) when it ends; the
metrics are computed from that file (uam_tools.results).

The run ends when the process hosting the sim node exits; the other processes then get
SIGINT (SIGTERM, then SIGKILL after a timeout). A process that exits early, or a sim node
that fails (a lockstep timeout names the silent node), ends the run with
:class:`~uam_tools.processes.GraphError` naming the node.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Iterable

import numpy as np
import yaml

from uam_core import params as params_mod
from uam_runtime.interfaces import ARM, CLIK, NODES, QUAD, RECORDER, SIM

from .domains import allocate_domain_id
from .processes import (CONTAINER, CONTAINER_EXECUTABLE, DEFAULT_CONFIG, DEFAULT_INSTALL,
                        GraphError, GraphInterrupted, NodeProcess, describe_exit, executable,
                        last_line, node_environment, stop_all)
from .progress import GraphProgress
from .results import (load_trace, lost_line, print_result, run_data, run_problems,
                      trace_metrics)


def _check_inputs(files, duration, outputs: dict, record) -> None:
    """Check what can be checked before a node starts.

    What can be checked before a node starts: each file as a whole (unreadable, not
    UTF-8, not YAML, a key twice, a section for a node that does not exist: rcl's parser
    would say less), the duration against one control period, and that the output files
    can be written (rather than fail after the run). Bad values are left to the nodes,
    which name node, key, value and file.
    """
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


def _placement(env: dict, isolated: bool) -> tuple[dict, dict]:
    """The environments of the graph's process(es) and of the recorder.

    Composed, the recorder runs at normal priority: the container keeps one core busy and sends on
    DDS from a second thread, and the recorder takes the rest of the other core (SCHED_IDLE would
    starve it behind any other load). Isolated, the four node processes share the cores and the
    recorder runs SCHED_IDLE, only where they leave a core idle. UAM_PIN=1 pins the container to
    the first core and the recorder to the second.
    """
    if isolated:
        return env, env
    recorder = dict(env, UAM_RECORDER_SCHED=env.get('UAM_RECORDER_SCHED', 'normal'))
    cores = sorted(os.sched_getaffinity(0))
    if env.get('UAM_PIN', '') == '1' and len(cores) >= 2 and 'UAM_CPUS' not in env:
        return dict(env, UAM_CPUS=str(cores[0])), dict(recorder, UAM_CPUS=str(cores[1]))
    return env, recorder


def _write_node_params(run_dir: Path, per_node: dict, nodes) -> Path:
    """Write the run's own settings as a params file, one section per node.

    The run's own settings as a params file with one section per node (in a composed
    process ``-p`` would set a key on every node). Written last, so it wins.
    """
    sections = {name: {'ros__parameters': dict(per_node[name])}
                for name in nodes if per_node.get(name)}
    path = run_dir / 'run_params.yaml'
    path.write_text(yaml.safe_dump(sections, default_flow_style=False) if sections else '{}\n')
    return path


def run_graph(config_dir=DEFAULT_CONFIG, scenario: str = 'nominal', controller: str = 'stwca',
              duration: float | None = None, json_out: bool = False, lockstep: bool = True,
              extra_params=None, progress: bool = True, *, node_params: dict | None = None,
              trace_file: str | os.PathLike | None = None, domain_id: int | None = None,
              timeout: float | None = None, log_dir: str | os.PathLike | None = None,
              install: str | os.PathLike = DEFAULT_INSTALL, timing: bool = False,
              on_started=None, nodes: Iterable[str] = NODES, plant: str | None = None,
              csv_out: str | os.PathLike | None = None, keep_run: dict | None = None,
              record: str | os.PathLike | None = None, isolated: bool = False,
              view: tuple[str, int] | None = None, stop=None) -> dict:
    """Run the four-node graph once and return its metrics (the keys of ``uam batch``).

    :param config_dir: the config folder.
    :param scenario: the scenario; ``controller`` the controller.
    :param duration: the simulated time [s] (None: ``scenario.duration``).
    :param json_out: print the metrics as one JSON object on stdout (False: a short table;
        None: print nothing). Progress goes to stderr.
    :param lockstep: lockstep (deterministic) or real-time mode.
    :param extra_params: params files after the standard four, for every node.
    :param progress: a progress line on stderr.
    :param node_params: {node: {key: value}} for one node (e.g. the sim node's
        ``command_timeout``, ``real_time_factor``), in the run's node-section params file.
    :param trace_file: keep the trajectory the plant integrated in this .npz.
    :param domain_id: None = $ROS_DOMAIN_ID if set, else a free one (see allocate_domain_id).
    :param timeout: wall seconds for the whole run (None: no limit; the sim node's own
        timeouts still apply).
    :param log_dir: keep the node logs here (default: a temporary folder, removed after a
        successful run).
    :param install: the colcon workspace's install folder.
    :param timing: each node writes per-tick wall times; the result then has
        'timing_files'.
    :param on_started: called as on_started(procs: {process name: NodeProcess}, domain_id)
        once the nodes are started (tests use it to disturb a run; the process names are the
        node names when isolated, else uam_container, and the recorder).
    :param nodes: the nodes to start (the sim node always; a test may stand in for another
        one).
    :param plant: override scenario.plant (multibody or paper).
    :param csv_out: write the time series as `uam batch` does (uam_tools.runs.write_csv).
    :param keep_run: a dict that receives the run's RunData under 'run' (for plots).
    :param record: an MCAP file; the recorder node starts first, the sim waits for it too,
        and the result gets 'bag', 'recorded' and 'published' (per topic: what is in the file
        and what the nodes sent).
    :param isolated: one process per node (default: the nodes composed in one
        uam_container).
    :param view: (host, port) of a live Foxglove view served by the recorder
        (uam_tools.view; needs ``record``); the recorder's line with the URL goes to stderr.
    :param stop: a threading.Event; set, the run stops as on Ctrl-C (GraphInterrupted): for
        runs driven from a thread, which no signal reaches.
    :return: the metrics and timing of the run.
    :raises GraphError: naming the node, if a node fails.
    :raises GraphInterrupted: on Ctrl-C (or ``stop``).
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
        graph_env, recorder_env = _placement(env, isolated)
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
            if duration is not None:  # the bag's metadata says what ran
                p_rec['scenario.duration'] = float(duration)
            # composed: the container's record stream, one reader for every topic
            # (uam_runtime.record_stream); isolated: a raw reader per topic
            procs[RECORDER] = start_recorder(record, p_rec, recorder_env, run_dir, install,
                                             gate=() if not isolated else recorder_gate(nodes),
                                             stream=not isolated, wait=isolated or bool(view),
                                             view=view)
            if view:
                _say_view(procs[RECORDER])
            sim['expected_nodes'] = list(sim.get('expected_nodes', nodes[1:])) + [RECORDER]
        base_args += ['--params-file', str(_write_node_params(run_dir, per_node, nodes))]
        if isolated:
            host = {name: name for name in nodes}
            for name in nodes:
                procs[name] = NodeProcess(name, [str(executable(name, install))] + base_args,
                                          env, run_dir, pipe_stdout=(name == SIM))
        else:
            host = {name: CONTAINER for name in nodes}
            argv = [str(executable(CONTAINER_EXECUTABLE, install)), '--nodes', ','.join(nodes)]
            procs[CONTAINER] = NodeProcess(CONTAINER, argv + base_args, graph_env, run_dir,
                                           pipe_stdout=True)
        driver = procs[host[SIM]]
        prog = GraphProgress(driver.popen.stdout, progress)
        if on_started is not None:
            on_started(procs, domain_id)
        _monitor(procs, driver, prog, wall0, timeout, run_dir, stop)
        rc = driver.poll()
        prog.finish()
        if rc != 0:
            line = last_line(driver.log)
            if rc < 0:  # killed from outside: that is the news, not its last log line
                hosted = [n for n, h in host.items() if h == driver.name]
                raise GraphError(f'{driver.name} stopped ({describe_exit(rc)}) at sim '
                                 f't={prog.t:.3f} s' + (f' (hosting {", ".join(hosted)})'
                                                        if hosted != [driver.name] else ''),
                                 SIM, str(run_dir))
            raise GraphError(line or f'{driver.name} failed ({describe_exit(rc)})',
                             _culprit(line), str(run_dir))
        # The graph first, the recorder last: it drains what is still in flight, and is
        # told what was published and what went wrong (the bag's uam_run_status).
        stop_all({n: pr for n, pr in procs.items() if n != RECORDER})
        if not trace.exists():
            raise GraphError(f'{SIM}: finished but wrote no trace ({trace})', SIM, str(run_dir))
        p = params_mod.load(files, node_name=SIM, strict_unknown=False)
        if plant is not None:
            p['scenario.plant'] = plant
        parts = {}
        for n, f in part.items():
            if f.exists():
                parts[n] = load_trace(f)
            elif n in host:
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
        problems = run_problems(result)
        if record is not None:
            result['bag'] = str(record)
            result['published'] = published_counts({n: procs[h].log for n, h in host.items()})
            (run_dir / STATUS_FILE).write_text(json.dumps(
                {'published': result['published'], 'problems': problems}))
            stop_all(procs)
            result['recorded'] = _logged_json(procs[RECORDER].log, 'recorder: counts ')
            lost = {t: (result['recorded'].get(t, 0), n) for t, n in result['published'].items()
                    if result['recorded'].get(t, 0) != n}
            if lost:
                problems.append(lost_line(lost))
        result['status'] = 'degraded' if problems else 'ok'
        result['problems'] = problems
        result['total_wall_time'] = time.monotonic() - wall0
        result['domain_id'] = int(domain_id)
        result['process_mode'] = 'isolated' if isolated else 'composed'
        if trace_file:
            result['trace_file'] = str(trace)
        if timing:
            result['timing_files'] = timing_files
        ok = not problems  # (a degraded run keeps its logs)
        if problems:
            result['log_dir'] = str(run_dir)
    except KeyboardInterrupt:
        raise GraphInterrupted('interrupted', None, str(run_dir)) from None
    except params_mod.ParamError as exc:
        raise GraphError(str(exc), code=2) from None
    except OSError as exc:
        where = f'{exc.filename}: ' if getattr(exc, 'filename', None) else ''
        raise GraphError(f'{where}{exc.strerror or exc}', None, str(run_dir), code=2) from None
    finally:
        stop_all(procs)
        if lease is not None:
            lease.close()
        if own_dir and ok and not timing:
            shutil.rmtree(run_dir, ignore_errors=True)
    print_result(result, json_out)
    return result


def recorder_gate(nodes) -> list[str]:
    """Return the publishers the recorder must have matched before it lets the sim start.

    :param nodes: the nodes of the run.
    :return: the gate as 'topic=count' items (how many publishers of each topic).
    """
    from uam_runtime.topics import (TOPIC_CLOCK, TOPIC_CMD_EFFORT, TOPIC_CMD_WRENCH,
                                    TOPIC_DIAGNOSTICS, TOPIC_DISTURBANCE, TOPIC_EE_DESIRED,
                                    TOPIC_EE_POSE, TOPIC_REF_ARM, TOPIC_REF_BASE, TOPIC_ROTORS)
    gate = {TOPIC_CLOCK: 1, TOPIC_EE_POSE: 1, TOPIC_ROTORS: 1, TOPIC_DISTURBANCE: 1}
    if CLIK in nodes:
        gate.update({TOPIC_REF_BASE: 1, TOPIC_REF_ARM: 1, TOPIC_EE_DESIRED: 1})
    if QUAD in nodes:
        gate[TOPIC_CMD_WRENCH] = 1
    if ARM in nodes:
        gate[TOPIC_CMD_EFFORT] = 1
    gate[TOPIC_DIAGNOSTICS] = 1 + (QUAD in nodes) + (ARM in nodes)
    return [f'{t}={n}' for t, n in gate.items()]


STATUS_FILE = 'run_status.json'  # what the run tells the recorder before it stops it


def start_recorder(path: Path, p: dict, env: dict, run_dir: Path, install: Path,
                   timeout: float = 30.0, gate=(), stream: bool = False,
                   wait: bool = True, view: tuple[str, int] | None = None) -> 'NodeProcess':
    """Start the recorder node, subscribed to every topic before anything publishes.

    Or, with ``stream``, to a composed process's record stream.

    :param path: the bag to write.
    :param p: the run's parameters (its metadata).
    :param env: the node's environment; ``run_dir`` the run's folder; ``install`` the
        workspace's install folder.
    :param timeout: seconds to wait for it to say it is ready.
    :param gate: the publishers it must have matched before the sim starts
        (:func:`recorder_gate`).
    :param stream: record the composed process's stream instead of subscribing.
    :param wait: until it says it is ready (else the caller starts the graph meanwhile: the
        sim waits for the recorder's readers before tick 0, and a recorder that fails to
        start ends the run naming it).
    :param view: (host, port) of a live view it serves (None: none).
    :return: its process.
    :raises GraphError: naming the recorder, if it fails to start.
    """
    from .batch_bag import run_metadata
    exe = install / 'uam_tools' / 'lib' / 'uam_tools' / 'recorder'
    if not os.access(exe, os.X_OK):
        raise GraphError(f'{RECORDER}: executable {exe} not found (run scripts/setup.sh)',
                         RECORDER)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = run_dir / 'recorder_metadata.json'
    meta.write_text(json.dumps(run_metadata(p, 'graph')))
    argv = [str(exe), '--ros-args', '-p', f'output:={path.resolve()}',
            '-p', f'metadata_file:={meta}', '-p', f'status_file:={run_dir / STATUS_FILE}']
    if gate:
        argv += ['-p', 'gate:=[' + ', '.join(f"'{g}'" for g in gate) + ']']
    if stream:
        argv += ['-p', 'stream:=true']
    if view:
        argv += ['-p', f'view_host:={view[0]}', '-p', f'view_port:={int(view[1])}']
    proc = NodeProcess(RECORDER, argv, env, run_dir)
    if not wait:
        return proc
    deadline = time.monotonic() + timeout
    try:
        while 'recorder: ready' not in proc.log.read_text(errors='replace'):
            if proc.poll() is not None:
                raise GraphError(last_line(proc.log) or f'{RECORDER} failed to start',
                                 RECORDER, str(run_dir))
            if time.monotonic() > deadline:
                raise GraphError(f'{RECORDER}: not ready after {timeout:g} s', RECORDER,
                                 str(run_dir))
            time.sleep(0.05)
    except BaseException:
        proc.stop()  # its own session: nothing else would stop it
        raise
    return proc


def _say_view(recorder: NodeProcess) -> None:
    """Print the recorder's live-view line (the URL to open) on stderr."""
    import sys
    for line in recorder.log.read_text(errors='replace').splitlines():
        if 'live view at ' in line:
            print(f'uam run: {line.split("recorder: ", 1)[-1]}', file=sys.stderr, flush=True)
            return


def _logged_json(log: Path, prefix: str) -> dict:
    for line in reversed(log.read_text(errors='replace').splitlines()):
        if prefix in line:
            try:
                return json.loads(line.split(prefix, 1)[1])
            except json.JSONDecodeError:  # a line cut by a kill
                continue
    return {}


def published_counts(logs: dict[str, Path]) -> dict:
    """Messages per topic that the graph's nodes report having published.

    :param logs: {node name: the log of the process that hosted it}.
    """
    total: dict[str, int] = {}
    for name, log in logs.items():
        for topic, n in _logged_json(log, f'{name}: published ').items():
            total[topic] = total.get(topic, 0) + n
    return total


def _culprit(line: str) -> str | None:
    """The node a sim error line names first (the one that failed to answer)."""
    hits = [(line.find(n), n) for n in (CLIK, QUAD, ARM) if n in line]
    return min(hits)[1] if hits else SIM


def _stopped_limit() -> float:
    """Seconds a process of the run may stay stopped: UAM_STOPPED_LIMIT, default 30."""
    try:
        value = float(os.environ.get('UAM_STOPPED_LIMIT', '30'))
    except ValueError:
        return 30.0
    return value if 0.0 < value <= 86400.0 else 30.0


def _stopped(pid: int) -> bool:
    """Return whether process `pid` is stopped by a signal.

    Whether process `pid` is stopped by a signal (state T in /proc; a debugger's
    tracing stop, t, is not counted).
    """
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] == 'T'
    except (OSError, IndexError):
        return False


def _monitor(procs: dict, driver: NodeProcess, prog: GraphProgress, wall0: float, timeout,
             run_dir: Path, stop=None) -> None:
    """Watch the processes of a run until the driver exits.

    Until the driver (the process hosting the sim node) exits: any other process that
    stops ends the run, naming it (and the node its last line names); `stop` set
    (a threading.Event) ends it as Ctrl-C does.
    """
    stopped_since: dict[str, float] = {}
    limit = _stopped_limit()
    while driver.poll() is None:
        if stop is not None and stop.is_set():
            raise KeyboardInterrupt
        now = time.monotonic()
        for name, proc in procs.items():
            # A process stopped (SIGSTOP, a terminal's Ctrl-Z) holds the whole lockstep
            # graph, and nothing inside it can say so: after `limit` s, this does.
            if _stopped(proc.pid):
                since = stopped_since.setdefault(name, now)
                if now - since > limit:
                    raise GraphError(f'{name} is stopped (SIGSTOP) for more than {limit:g} s '
                                     f'at sim t={prog.t:.3f} s: the run cannot go on',
                                     name if name in NODES or name == RECORDER else SIM,
                                     str(run_dir))
            else:
                stopped_since.pop(name, None)
            if proc is driver:
                continue
            rc = proc.poll()
            if rc is not None:
                line = last_line(proc.log)
                detail = f': {line}' if line and rc > 0 else ''
                culprit = name if name in NODES or name == RECORDER else _culprit(line)
                raise GraphError(f'{name} stopped ({describe_exit(rc)}) at sim '
                                 f't={prog.t:.3f} s{detail}', culprit, str(run_dir))
        if timeout is not None and time.monotonic() - wall0 > timeout:
            raise GraphError(f'run timed out after {timeout:g} s (sim t={prog.t:.3f} s)', None,
                             str(run_dir))
        time.sleep(0.02)
