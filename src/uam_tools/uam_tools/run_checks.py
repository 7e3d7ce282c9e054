"""What `uam run`, `uam paper` and `uam replay` check before anything starts.

The values of their options (in range, a TCP port), the parameter files the nodes will read
(as batch mode reads them, with the nodes' own settings), ROS_DOMAIN_ID, and the files and
port a run will write or open: each refused with one line naming what is wrong.
"""

from __future__ import annotations

import argparse
import os
import stat
from pathlib import Path
from typing import Iterable

from uam_core import params as params_mod
from uam_core.params import SCENARIO_SPECS, Spec
from uam_runtime.interfaces import SIM
from uam_runtime.parameters import NODE_PARAMS

from .argtypes import positive


def in_range(low: float, high: float, what: str):
    """Return an argparse type: a finite number > 0 in [low, high].

    Every bound here is a duration, a rate or a factor; anything else is a usage error
    (exit 2) naming the range and where it comes from.

    :param low: the lowest value (0: any number > 0).
    :param high: the highest value.
    :param what: where the bounds come from, for the message.
    :return: the type: a function of the option's text returning the number.
    """
    def number(text: str) -> float:
        value = positive(text)  # finite and > 0, or its own one-line error
        if not low <= value <= high:
            span = f'(0, {high:g}]' if low == 0.0 else f'[{low:g}, {high:g}]'
            raise argparse.ArgumentTypeError(f'{text}: must be in {span} ({what})')
        return value
    return number


def _node_range(key: str) -> tuple[float, float]:
    spec = NODE_PARAMS[SIM][key]
    return spec.low, spec.high


#: The bounds the nodes enforce, applied by the command line before anything starts.
DURATION = in_range(0.0, SCENARIO_SPECS['scenario.duration'].high,
                    'scenario.duration, seconds of simulated time')
RTF = in_range(*_node_range('real_time_factor'), "the sim node's real_time_factor")
COMMAND_TIMEOUT = in_range(*_node_range('command_timeout'), "the sim node's command_timeout, "
                           'wall seconds')
#: `uam replay --rate`: sim seconds per wall second, as the sim node's real_time_factor.
REPLAY_RATE = in_range(*_node_range('real_time_factor'), 'sim seconds per wall second')

#: Keys of a parameter file that are a node's own and not the schema's: the nodes'
#: settings (uam_runtime.parameters.NODE_PARAMS), and those rclpy itself reads.
NODE_SETTINGS = frozenset(k for own in NODE_PARAMS.values() for k in own)
ROS_SETTINGS = ('use_sim_time', 'start_type_description_service')


def is_node_setting(key: str) -> bool:
    """Return whether ``key`` of a parameter file is a node's own setting, not the schema's.

    :param key: a flat key (``command_timeout``, ``qos_overrides./uam/odom.depth``).
    :return: true for the nodes' settings, rclpy's own and QoS overrides.
    """
    return key in NODE_SETTINGS or key in ROS_SETTINGS or key.startswith('qos_overrides.')


def _check_node_setting(node: str, key: str, value, setting, where: str) -> None:
    """Refuse a node's own setting of the wrong type or out of its range (one line)."""
    kind = setting.kind
    ok = {'bool': lambda v: isinstance(v, bool), 'string': lambda v: isinstance(v, str),
          'string_array': lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v)}
    if kind in ok:
        if not ok[kind](value):
            expected = {'bool': 'true or false', 'string': 'a string',
                        'string_array': 'a list of strings'}[kind]
            raise params_mod.ParamError(f'{where}: {node}: {key}: expected {expected}, got '
                                        f'{value!r}')
        return
    try:
        params_mod.check_value(key, value, Spec(kind, setting.description, setting.low,
                                                setting.high))
    except params_mod.ParamError as exc:
        raise params_mod.ParamError(f'{where}: {node}: {exc}') from None


def check_run_files(files: Iterable[str | Path]) -> dict:
    """Check the parameter files of a graph run as its nodes will, before any starts.

    The schema's keys as `uam batch` checks them (``uam_core.params.load``: the same one
    line for an unknown key, a missing key, a bad value or values that together describe
    no vehicle), each node's own settings (``NODE_PARAMS``: type and range) in the
    sections that node reads, and the scenario's disturbance as the sim node builds it.
    Without rclpy: nothing is started.

    :param files: the run's files in override order (config, trajectory, --params-file).
    :return: the checked values (the schema's keys).
    :raises uam_core.params.ParamError: one line naming the file and the key (and the node
        for a node's own setting).
    """
    from uam_core.disturbance import Disturbance
    files = [Path(f) for f in files]
    p = params_mod.load(files, node_setting=is_node_setting)
    for node, own in NODE_PARAMS.items():
        raw = {}
        for f in files:
            raw.update(params_mod.read_yaml_params(f, node))
        for key, setting in own.items():
            if key in raw:
                value, where = raw[key]
                _check_node_setting(node, key, value, setting, where)
    Disturbance(p)  # its own checks (Dryden turbulence needs a mean wind), as the sim node's
    return p


#: ROS_DOMAIN_IDs DDS can use: the RTPS port of domain 233 would pass 65535.
DOMAIN_ID_MAX = 232


def check_ros_domain_id(environ=os.environ) -> None:
    """Refuse a ROS_DOMAIN_ID that no node could use, before anything starts.

    Unset or empty is fine (a free id is taken).

    :param environ: the environment (default: this process's).
    :raises ValueError: one line naming the variable and the accepted range.
    """
    text = environ.get('ROS_DOMAIN_ID', '')
    if not text.strip():
        return
    try:
        value = int(text.strip(), 10)
    except ValueError:
        value = None
    if value is None or not 0 <= value <= DOMAIN_ID_MAX:
        raise ValueError(f'ROS_DOMAIN_ID={text!r}: not an integer in 0..{DOMAIN_ID_MAX} '
                         '(unset it to let uam take a free one)')


def check_new_file(option: str, path: Path) -> None:
    """Check before the nodes start that a file the run creates (the bag) can be created.

    It is created and removed again.

    :param option: the option that names it, for the message.
    :param path: the file.
    :raises ValueError: naming the option: the file exists, a folder or another non-regular
        file is in the way, a parent cannot be made, no permission.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ValueError(f'{option} {path}: cannot create it ({exc.strerror})') from None
    if st is not None:
        kind = 'a folder' if stat.S_ISDIR(st.st_mode) else 'not a regular file'
        raise ValueError(f'{option} {path}: ' + ('file exists; refusing to overwrite it'
                                                 if stat.S_ISREG(st.st_mode) else kind))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except OSError as exc:
        raise ValueError(f'{option} {path}: cannot create it ({exc.strerror})') from None
    os.close(fd)
    os.unlink(path)


def check_output_kind(option: str, path) -> None:
    """Refuse an output that exists and is not a regular file.

    A FIFO would block the writer, a device would swallow the data.

    :param option: the option that names it, for the message.
    :param path: the output (None: not given, nothing to check).
    :raises ValueError: naming the option.
    """
    if path is None:
        return
    try:
        st = os.stat(path)
    except OSError:
        return  # not there yet: writing it says what is wrong, if anything
    if not stat.S_ISREG(st.st_mode):
        kind = 'a folder' if stat.S_ISDIR(st.st_mode) else 'not a regular file'
        raise ValueError(f'{option} {path}: {kind}')


def check_port_free(host: str, port: int) -> None:
    """Refuse a live-view address that another program already listens on.

    The recorder opens the server only once the graph runs; checked here, a busy port is
    one line before anything starts instead of a failed run with an empty bag.

    :param host: the address the server is to listen on (--view-host).
    :param port: its TCP port (--view-port).
    :raises ValueError: if the address cannot be bound now.
    """
    import socket
    probe = socket.socket(socket.AF_INET6 if ':' in host else socket.AF_INET)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed one may linger
        probe.bind((host, port))
    except OSError as exc:
        raise ValueError(f'--view-port {port}: cannot listen on {host}:{port}: '
                         f'{exc.strerror or exc}') from None
    finally:
        probe.close()
