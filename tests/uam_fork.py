"""Run `uam` commands as processes forked from one interpreter that has loaded uam_tools.

A `uam` process spends one to three seconds importing numpy, scipy, numba and rclpy before
it reads its arguments; the suite runs a few hundred of them. Here a server process (one
per pytest worker, started on first use) imports what the console script imports, once;
each command is a child forked from it. The child is a process of its own, as a user's
`uam` is: a new session, its own working directory and environment, stdin from /dev/null,
stdout and stderr to files, SIGINT raising KeyboardInterrupt and the other signals at
their defaults, and a normal interpreter exit (atexit handlers, buffers flushed) with the
exit status of `uam_tools.entry.main`. Only the imports are shared.

What depends on the imports themselves is not run this way: a signal while the command
line loads (tests/test_cli.py), an environment that changes what is imported
(UAM_KERNELS), and ``UAM_TEST_FORK=0`` runs every command in a fresh interpreter, as
before, to compare.
"""

from __future__ import annotations

import atexit
import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
UAM = str(ROOT / '.venv' / 'bin' / 'uam')
# read at import time by the packages the server loads: a child cannot change them
IMPORT_TIME_ENV = ('UAM_KERNELS',)
_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2,
            signal.SIGCHLD, signal.SIGALRM)


def _read_line(fd: int) -> bytes:
    """Read one request line, unbuffered (a forked child must inherit no buffered input).

    :param fd: the file descriptor of the requests.
    :return: the line without its newline; b'' at end of file.
    """
    data = b''
    while not data.endswith(b'\n'):
        chunk = os.read(fd, 65536)
        if not chunk:
            return b''
        data += chunk
    return data[:-1]


def _child(req: dict, fds: tuple[int, ...]) -> list[str]:
    """Make this forked process the command's own, as a fresh `uam` would start.

    :param req: the request: argv, cwd, env, stdout and stderr paths.
    :param fds: the server's protocol file descriptors, closed here.
    :return: the command's arguments.
    """
    os.setsid()
    for fd in fds:
        os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    for target, path in ((1, req['stdout']), (2, req['stderr'])):
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, target)
        os.close(fd)
    os.chdir(req['cwd'])
    os.environ.clear()
    os.environ.update(req['env'])
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    signal.signal(signal.SIGINT, signal.default_int_handler)  # Python's own at start-up
    for s in _SIGNALS:
        signal.signal(s, signal.SIG_DFL)
    sys.argv = [UAM, *req['argv']]
    return list(req['argv'])


def _exit_as_python_would(main, args) -> None:
    """Run ``main(args)`` and end this process as the interpreter would, but for one step.

    The threads of the native libraries (OpenBLAS, numba) exist only in the server, not
    in a forked child, and their libraries' exit handlers wait for them for ever: the
    child ends with os._exit after Python's own exit steps (uncaught exceptions printed,
    non-daemon threads joined, atexit handlers run, stdout and stderr flushed).

    :param main: the entry point; returns the exit status.
    :param args: its arguments.
    """
    import atexit
    import threading
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    except KeyboardInterrupt:
        code = 'KeyboardInterrupt'
    except BaseException:  # noqa: BLE001 - printed, as an uncaught exception is
        sys.excepthook(*sys.exc_info())
        code = 1
    if code is None:
        code = 0
    elif not isinstance(code, int):
        if code != 'KeyboardInterrupt':
            print(code, file=sys.stderr)
    threading._shutdown()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    if code == 'KeyboardInterrupt':  # Python ends such a process by SIGINT itself
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    os._exit(code if isinstance(code, int) else 1)


def _load_kernels() -> None:
    """Load the compiled kernels (numba's cache, 0.5 s a process) by one batch tick.

    Only the loading is shared: a child computes every tick of its own run. A failure
    here is left to the commands, which then load them themselves and report it.
    """
    from uam_core import params
    from uam_core.schedule import Simulation
    try:
        Simulation(params.load(params.config_files(ROOT / 'config', 'nominal', 'stwca'))).tick()
    except Exception:  # noqa: BLE001 - see above: the children meet it again, and say it
        pass


def serve() -> None:
    """Serve requests on stdin (a JSON line each), answering on stdout: pid, then status.

    Returns only in a forked child, after which the caller runs the command.
    """
    requests, answers = 0, os.dup(1)
    os.dup2(2, 1)  # the server prints nothing; a stray print goes to its stderr
    from uam_tools import cli, entry  # noqa: F401 - what `uam` imports before it reads argv
    cli.build_parser()
    from uam_tools import analysis, bag, graph  # noqa: F401 - most commands' next imports
    _load_kernels()

    def say(obj):
        os.write(answers, (json.dumps(obj) + '\n').encode())
    while True:
        line = _read_line(requests)
        if not line:
            os._exit(0)
        req = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            _exit_as_python_would(entry.main, _child(req, (requests, answers)))
        say({'pid': pid})
        _, status = os.waitpid(pid, 0)
        say({'returncode': os.waitstatus_to_exitcode(status)})


class _Server:
    """The client side: one server process, one command at a time."""

    def __init__(self):
        self.proc = None
        self.lock = threading.Lock()
        self.env = None
        self.pending = b''

    def _start(self):
        self.env = dict(os.environ)
        self.pending = b''
        self.proc = subprocess.Popen([sys.executable, __file__, '--serve'], cwd=ROOT,
                                     env=self.env, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     start_new_session=True)

    def _answer(self, wait_s):
        """The server's next answer; None when none came within ``wait_s`` seconds."""
        fd = self.proc.stdout.fileno()
        while b'\n' not in self.pending:
            ready, _, _ = select.select([fd], [], [], wait_s)
            if not ready:
                return None
            chunk = os.read(fd, 65536)
            if not chunk:
                raise RuntimeError('tests/uam_fork.py: the server process ended')
            self.pending += chunk
        line, _, self.pending = self.pending.partition(b'\n')
        return json.loads(line)

    def run(self, argv, cwd, env, timeout):
        with self.lock:
            if self.proc is None or self.proc.poll() is not None:
                self._start()
            if any(env.get(k) != self.env.get(k) for k in IMPORT_TIME_ENV):
                return None
            with tempfile.TemporaryDirectory(prefix='uam-fork-') as d:
                req = {'argv': [str(a) for a in argv], 'cwd': str(cwd), 'env': env,
                       'stdout': f'{d}/out', 'stderr': f'{d}/err'}
                self.proc.stdin.write((json.dumps(req) + '\n').encode())
                self.proc.stdin.flush()
                pid = self._answer(60)['pid']
                done = self._answer(timeout)
                if done is None:
                    os.killpg(pid, signal.SIGKILL)
                    self._answer(60)
                    raise subprocess.TimeoutExpired([UAM, *req['argv']], timeout)
                return subprocess.CompletedProcess(
                    [UAM, *req['argv']], done['returncode'],
                    Path(req['stdout']).read_text(errors='replace'),
                    Path(req['stderr']).read_text(errors='replace'))

    def close(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


_SERVER = _Server()
atexit.register(_SERVER.close)


def run(args, cwd=ROOT, env=None, timeout=300) -> subprocess.CompletedProcess:
    """Run `uam ARGS` to its end, its output captured as text, like subprocess.run.

    :param args: the arguments after `uam` (str() of each is passed).
    :param cwd: its working directory.
    :param env: its whole environment (default: this process's).
    :param timeout: seconds before it is killed (its session) and TimeoutExpired raised.
    :return: the CompletedProcess: returncode (negative: killed by that signal), stdout,
        stderr.
    :raises subprocess.TimeoutExpired: when it outlived ``timeout``.
    """
    env = dict(os.environ if env is None else env)
    if os.environ.get('UAM_TEST_FORK', '1') != '0':
        done = _SERVER.run(args, cwd, env, timeout)
        if done is not None:
            return done
    return subprocess.run([sys.executable, '-m', 'uam_tools.entry', *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True,
                          stdin=subprocess.DEVNULL, timeout=timeout)


if __name__ == '__main__' and sys.argv[1:] == ['--serve']:
    serve()
