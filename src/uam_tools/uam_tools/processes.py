"""The processes of a run: their environment, start, failure reports and stop.

Each process runs a colcon-installed executable (ros_ws/install/<pkg>/lib/<pkg>/<exe>) in
its own process group, with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the run's
ROS_DOMAIN_ID (docs/design.md section 4), its stdout and stderr in a log file.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

from uam_runtime.interfaces import ARM, CLIK, QUAD, SIM

ROOT = Path(__file__).resolve().parents[3]
DEFAULT_CONFIG = ROOT / 'config'
DEFAULT_INSTALL = ROOT / 'ros_ws' / 'install'
VENV = ROOT / '.venv'

EXECUTABLES = {SIM: ('uam_sim_node', 'sim_node'), CLIK: ('uam_clik_node', 'clik_node'),
               QUAD: ('uam_control_node', 'quad_controller'),
               ARM: ('uam_control_node', 'arm_controller')}
# the container of uam_runtime: any set of the nodes in one process
CONTAINER = 'uam_container'
CONTAINER_EXECUTABLE = ('uam_runtime', 'uam_container')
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
    """Return the environment of a node process: what scripts/env.sh gives, plus isolation.

    :param domain_id: the run's ROS_DOMAIN_ID.
    :param install: the colcon workspace's install folder.
    :param base: the environment to start from (default: this process's).
    :return: the environment.
    """
    env = dict(os.environ if base is None else base)
    packages = {p for p, _ in EXECUTABLES.values()} | {'uam_core', 'uam_runtime', 'uam_tools'}
    for pkg in sorted(packages):
        prefix = install / pkg
        _read_dsv(prefix, prefix / 'share' / pkg / 'package.dsv', env, set())
    ament = [x for x in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if x]
    if str(VENV) not in ament:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(ament + [str(VENV)])
    path = env.get('PATH', '').split(os.pathsep)
    if str(VENV / 'bin') not in path:
        env['PATH'] = os.pathsep.join([str(VENV / 'bin')] + path)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # docs/design.md section 4: a hard rule
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env.setdefault('UAM_SCHED', 'batch')  # see uam_runtime.executor.set_scheduling
    # Fast DDS transport and heartbeat settings for a recorder in another process (the file
    # says why); a profiles file of the caller's own wins.
    if (DEFAULT_CONFIG / 'dds' / 'fastdds.xml').is_file():
        env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                       str(DEFAULT_CONFIG / 'dds' / 'fastdds.xml'))
    return env


def executable(node, install: Path = DEFAULT_INSTALL) -> Path:
    """Return the installed executable of a node name (EXECUTABLES) or a (package, executable).

    :param node: a node name, or (package, executable).
    :param install: the colcon workspace's install folder.
    :return: the path.
    :raises GraphError: when it is not installed (run scripts/setup.sh).
    """
    pkg, exe = EXECUTABLES[node] if isinstance(node, str) else node
    path = install / pkg / 'lib' / pkg / exe
    if not os.access(path, os.X_OK):
        raise GraphError(f'{exe}: executable {path} not found (run scripts/setup.sh)',
                         node if isinstance(node, str) else None)
    return path


# ---------------------------------------------------------------------------------------
# Processes

def describe_exit(rc: int) -> str:
    """Return how a process ended, in words ('exit code 1', 'killed by SIGKILL').

    :param rc: its return code (negative: the signal that killed it).
    :return: the words.
    """
    if rc < 0:
        try:
            return f'killed by {signal.Signals(-rc).name}'
        except ValueError:
            return f'killed by signal {-rc}'
    return f'exit code {rc}'


def last_line(path: Path) -> str:
    """Return the last meaningful line a node wrote (its one-line error when it failed).

    :param path: the node's log file.
    :return: the line ('' for an empty or unreadable log).
    """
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


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the process that started it dies.

    A `uam` killed by SIGKILL would otherwise leave its nodes and recorder running; SIGTERM
    lets the recorder close its bag. Linux's PR_SET_PDEATHSIG; elsewhere nothing.
    """
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


class NodeProcess:
    """A node process of a run: its name, its Popen and the log file it writes."""

    def __init__(self, name: str, argv: list[str], env: dict, log_dir: Path,
                 pipe_stdout: bool = False):
        self.name = name
        self.log = log_dir / f'{name}.log'
        self._log_fd = open(self.log, 'wb')
        self.popen = subprocess.Popen(
            argv, env=env, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipe_stdout else self._log_fd, stderr=self._log_fd,
            start_new_session=True,  # its own process group: signals go to it alone
            preexec_fn=_die_with_parent)

    @property
    def pid(self) -> int:
        """Return the process's id."""
        return self.popen.pid

    def poll(self):
        """Return the exit code, or None while it runs."""
        return self.popen.poll()

    def signal(self, sig) -> None:
        """Send a signal to the process (nothing if it has ended).

        :param sig: the signal.
        """
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = STOP_TIMEOUT) -> int:
        """Stop the process: SIGINT to the group, then SIGTERM, then SIGKILL.

        :param timeout: seconds to wait after each signal.
        :return: the exit code.
        """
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


def stop_all(procs: dict, timeout: float = STOP_TIMEOUT) -> None:
    """Stop every node: SIGINT at once, then SIGTERM and SIGKILL.

    SIGTERM / SIGKILL go to the ones still running, ``timeout`` seconds after each. A Ctrl-C
    meanwhile skips to the next signal instead of leaving processes behind; it is raised again
    once all are gone.

    :param procs: {name: NodeProcess}.
    :param timeout: seconds to wait after each signal.
    :raises KeyboardInterrupt: a Ctrl-C came meanwhile (once every process has ended).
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
            deadline = time.monotonic() + timeout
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


class Signals:
    """Signals as KeyboardInterrupt (or a handler) while a command runs.

    Ctrl-C, SIGTERM and SIGHUP raise KeyboardInterrupt while a command runs (also when started
    where SIGINT was ignored, as for a background job of a script), or call `handler`
    (signum, frame) instead; restored afterwards.
    """

    def __init__(self, handler=None):
        self.handler = handler or self._stop

    def __enter__(self):
        """Install the signal handlers."""
        self.main = threading.current_thread() is threading.main_thread()
        if self.main:
            self.previous = {s: signal.getsignal(s)
                             for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
            for s in self.previous:
                signal.signal(s, self.handler)
        return self

    @staticmethod
    def _stop(signum, frame):
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        """Restore the signal handlers of before."""
        if self.main:
            for s, handler in self.previous.items():
                signal.signal(s, handler)
