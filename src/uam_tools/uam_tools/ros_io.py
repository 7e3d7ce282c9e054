"""What the four nodes share: topics, inputs, tick bookkeeping and parameter declaration.

This is the rclpy side of uam_core (which never imports rclpy). The per-tick messages are
published and taken as serialized bytes (uam_tools.wire: templates and decoders, bit for
bit float64); the subscriptions that carry them are ``raw=True``.

Time: tick k is stamped ``k * round(1e9 / rates.control)`` nanoseconds; the time a node
computes with is ``k * (1.0 / rates.control)`` (the batch loop's ``t = k * tc``), the tick
index being recovered from the stamp, so no float time is ever accumulated or rounded.

Parameters: one schema, ``uam_core.params`` (ALL_SPECS, active_specs, check_value). A node
declares the keys it uses with a ParameterDescriptor built from each Spec (description,
FloatingPointRange, read_only for structural keys) after registering its on-set callback,
so a bad value from a ``--params-file`` is refused at start-up; :class:`StartupError`
carries the one-line message (node, key, value) that :func:`main` prints.
"""

from __future__ import annotations

import array
import gc
import json
import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry as OdometryMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from uam_core import params as P

from uam_core.signals import Joints

from . import cdr, wire
from . import topics as T
from .topics import (TOPIC_CLOCK, TOPIC_CMD_EFFORT, TOPIC_CMD_WRENCH,  # noqa: F401 (nodes')
                     TOPIC_DIAGNOSTICS, TOPIC_DISTURBANCE, TOPIC_EE_DESIRED, TOPIC_EE_POSE,
                     TOPIC_JOINTS, TOPIC_ODOM, TOPIC_REF_ARM, TOPIC_REF_BASE, TOPIC_ROTORS)

# ---------------------------------------------------------------------------------------
# Node names (the topics, DESIGN.md section 7, are named in uam_tools.topics)

SIM, CLIK, QUAD, ARM, _ = P.NODE_NAMES
NODES = (SIM, CLIK, QUAD, ARM)

NO_JOINTS = Joints((math.nan, math.nan), (math.nan, math.nan), (0.0, 0.0))

# What each node takes per tick: (input name, topic, message type). Only what its uam_core
# block uses (the quadrotor controller no joint state or arm reference, the arm controller
# no base reference): every reader of a topic costs its publisher a delivery, on the tick's
# critical path. Before tick 0 the plant waits for the subscriptions of its own topics
# (odom, joint states) that this table lists.
INPUTS = {
    CLIK: (('odom', TOPIC_ODOM, OdometryMsg), ('joints', TOPIC_JOINTS, JointState)),
    QUAD: (('odom', TOPIC_ODOM, OdometryMsg), ('base', TOPIC_REF_BASE, MultiDOFJointTrajectory)),
    ARM: (('odom', TOPIC_ODOM, OdometryMsg), ('joints', TOPIC_JOINTS, JointState),
          ('arm', TOPIC_REF_ARM, JointTrajectory)),
}

# Reliable, volatile, keep-last: every tick's message is delivered to a matched reader, and
# a plain default-QoS subscriber (reliable, volatile, depth 10) is compatible. The history is
# deep because a reliable writer drops what falls out of it even if a slow reader (the
# recorder, on a busy machine) has not acknowledged it yet: 1000 ticks of slack.
DEPTH = 1000
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                 reliability=ReliabilityPolicy.RELIABLE)
# The base reference also stays with its publisher for a late subscriber (the plant asks
# for the last ones when a tick times out, to tell a silent CLIK from silent controllers);
# compatible with volatile subscribers.
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


# ---------------------------------------------------------------------------------------
# Time

def period_ns(rate: float) -> int:
    """Nanoseconds per tick: tick k is stamped k * period_ns(rate)."""
    return int(round(1e9 / rate))


def tick_of_ns(ns: int, per_ns: int) -> int | None:
    """None for a stamp off the grid or before t = 0."""
    k, rem = divmod(ns, per_ns)
    return k if rem == 0 and k >= 0 else None


def tick_of_bytes(data: bytes, per_ns: int) -> int | None:
    """Tick index of a serialized stamped message, None if off the grid; raises ValueError
    if the bytes are not a little-endian CDR message with a stamp."""
    return tick_of_ns(cdr.stamp_ns(data), per_ns)


# ---------------------------------------------------------------------------------------
# Diagnostics

def _fmt(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return str(v)


def diagnostics_bytes(ns: int, node: str, groups: dict[str, dict], level=DiagnosticStatus.OK,
                      message='') -> bytes:
    """A DiagnosticArray (serialized): one status per group, named '<node>/<group>', values
    as KeyValue strings. (A controller's come from uam_tools.topics.diagnostics_msg, as in
    batch mode.)"""
    return cdr.diagnostic_array(ns, '', [
        (int(level[0]) if isinstance(level, bytes) else int(level), f'{node}/{name}', message,
         node, [(str(k), _fmt(v)) for k, v in values.items()])
        for name, values in groups.items()])


# ---------------------------------------------------------------------------------------
# Tick synchronisation: compute tick k once the ROS clock reached t_k and every input
# stamped t_k is here. Never blocks: a callback only files its message and checks.

class TickSync:
    """Inputs by tick; ``compute(k, msgs)`` runs once per tick, in order, never blocking.

    Inputs are serialized messages (raw subscriptions); only the stamp is read here, the
    rest is decoded by ``compute`` for the one tick that is computed.

    A tick is ready when all named inputs stamped t_k have arrived and the node's clock
    (ROS time) has reached t_k. The node's timer calls :meth:`poll` at each firing; each
    input callback calls :meth:`put`. If a newer tick is complete, older incomplete ticks
    are dropped (real-time mode; in lockstep they never occur). A repeated first input
    for the last computed tick (the plant re-sends a tick it is still waiting on) calls
    ``resend(k)`` so the node re-publishes its outputs instead of computing twice.
    """

    def __init__(self, clock, per_ns: int, inputs: Iterable[str],
                 compute: Callable[[int, dict], None], resend: Callable[[int], None] | None,
                 record_timing: bool = False):
        self.clock = clock
        self.per_ns = per_ns
        self.inputs = tuple(inputs)
        self.compute = compute
        self.resend = resend
        self.buf: dict[int, dict] = {}
        self.done = -1
        self.dropped = 0
        self.off_grid = 0
        self.unreadable = 0
        self.timing: list[tuple[int, float, float]] | None = [] if record_timing else None

    def put(self, name: str, data: bytes) -> None:
        try:
            k = tick_of_bytes(data, self.per_ns)
        except ValueError:  # no readable stamp: malformed
            self.unreadable += 1
            return
        if k is None:
            self.off_grid += 1
            return
        if k <= self.done:
            # The plant re-sent a tick already computed: answer once, on its first input
            # (every input of the tick comes again, and would each trigger an answer).
            if k == self.done and name == self.inputs[0] and self.resend is not None:
                self.resend(k)
            return
        d = self.buf.setdefault(k, {})
        d[name] = data
        if len(d) == len(self.inputs):  # (otherwise nothing can be ready; the timer polls too)
            self.poll()

    def counts(self, malformed: int) -> dict[str, int]:
        """Inputs that were not computed: the node's diagnostics and its trace report them.
        dropped: ticks overtaken by a newer complete one (real-time mode only); off_grid:
        messages whose stamp is not a tick of this rate; malformed: messages without a
        readable stamp, and the node's `malformed` ticks whose messages did not decode."""
        return {'dropped_ticks': self.dropped, 'off_grid': self.off_grid,
                'malformed': self.unreadable + malformed}

    def poll(self) -> None:
        if not self.buf:
            return
        now_k = self.clock.now().nanoseconds // self.per_ns
        n = len(self.inputs)
        best = -1
        for k, d in self.buf.items():
            if k <= now_k and len(d) == n and k > best:
                best = k
        if best < 0:
            return
        msgs = self.buf.pop(best)
        for k in [k for k in self.buf if k < best]:
            del self.buf[k]
            self.dropped += 1
        self.done = best
        t0 = time.monotonic()
        self.compute(best, msgs)
        if self.timing is not None:
            self.timing.append((best, t0, time.monotonic()))


def subscribe_inputs(node, name: str, compute, resend, record_timing: bool) -> TickSync:
    """The node's raw subscriptions of INPUTS[name] feeding a TickSync, and its sim-time
    timer at rates.control (a tick whose inputs came before the clock is computed then)."""
    sync = TickSync(node.get_clock(), node.per_ns, [i[0] for i in INPUTS[name]], compute,
                    resend, record_timing=record_timing)
    for key, topic, msg_type in INPUTS[name]:
        node.create_subscription(msg_type, topic, lambda data, _k=key: sync.put(_k, data), QOS,
                                 raw=True)
    node.create_timer(node.per_ns * 1e-9, sync.poll)
    return sync


def save_timing(path: str, rows: list[tuple], names: tuple[str, ...]) -> None:
    """Per-tick wall times (CLOCK_MONOTONIC, comparable across processes) to an .npz."""
    if not path:
        return
    a = np.array(rows, dtype=float).reshape(-1, len(names))
    np.savez(path, **{n: a[:, i] for i, n in enumerate(names)})


# ---------------------------------------------------------------------------------------
# Parameters

class StartupError(Exception):
    """The node cannot start; the message is one line naming node, key and value."""


class NodeFailure(Exception):
    """The node ends the run with an error (one line)."""


@dataclass(frozen=True)
class NodeParam:
    """A node's own setting (not in the shared YAML schema): has a default."""

    kind: str  # 'double', 'bool', 'string', 'string_array'
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True


# Node-specific settings, by node. Passed with -p on the command line (or a node-scoped
# section of a params file); not part of batch mode. The two controller nodes have the
# same ones.
_CONTROLLER_PARAMS = {
    'timing_file': NodeParam('string', '', 'write per-tick wall times to this .npz'),
    'trace_file': NodeParam('string', '', 'write the command and the K1, K2 of each loop '
                            'of every tick to this .npz at the end (empty: off)'),
    'diagnostics_period': NodeParam('double', 0.01, 'sim seconds between /uam/diagnostics '
                                    'messages (0: every tick; only published while '
                                    'someone subscribes)', 0.0, 3600.0, read_only=False),
}
NODE_PARAMS: dict[str, dict[str, NodeParam]] = {
    SIM: {
        'lockstep': NodeParam('bool', True, 'wait for every command stamped t_k before stepping '
                              '(deterministic); false = wall-clock paced, latest commands held'),
        'command_timeout': NodeParam('double', 10.0, 'lockstep: wall seconds to wait for the '
                                     'commands of a tick before ending the run', 0.01, 3600.0,
                                     read_only=False),
        'startup_timeout': NodeParam('double', 60.0, 'wall seconds to wait for the other nodes '
                                     'to appear before tick 0', 0.1, 3600.0),
        'resend_period': NodeParam('double', 0.5, 'lockstep: re-publish the state of a tick not '
                                   'answered after this many wall seconds (lost at discovery)',
                                   0.01, 3600.0, read_only=False),
        'real_time_factor': NodeParam('double', 1.0, 'real-time mode: target sim seconds per '
                                      'wall second', 1e-3, 1e3, read_only=False),
        'stale_command_age': NodeParam('double', 0.1, 'real-time mode: a command older than '
                                       'this (sim seconds) is stale: failsafe hover thrust, zero '
                                       'arm effort', 1e-4, 3600.0, read_only=False),
        'expected_nodes': NodeParam('string_array', [CLIK, QUAD, ARM], 'nodes that must be up '
                                    'before tick 0 (clik, quad controller, arm controller)'),
        'trace_file': NodeParam('string', '', 'write the integrated trajectory to this .npz at '
                                'the end (empty: off)'),
        'timing_file': NodeParam('string', '', 'write per-tick wall times to this .npz (empty: '
                                 'off)'),
        'progress_period': NodeParam('double', 0.0, 'print "@progress t duration wall" on stdout '
                                     'every this many wall seconds (0: off)', 0.0, 3600.0),
        'diagnostics_period': NodeParam('double', 1.0, 'sim seconds between /uam/diagnostics '
                                        'messages', 0.0, 3600.0, read_only=False),
    },
    CLIK: {
        'timing_file': NodeParam('string', '', 'write per-tick wall times to this .npz'),
        'trace_file': NodeParam('string', '', 'write kappa_d and zeta_r of every tick to this '
                                '.npz at the end (empty: off)'),
    },
    QUAD: _CONTROLLER_PARAMS,
    ARM: _CONTROLLER_PARAMS,
}
_ALL_NODE_PARAMS = {k for d in NODE_PARAMS.values() for k in d}
_ROS_BUILTIN = ('use_sim_time', 'start_type_description_service')


def _model(k: str) -> bool:
    return k == 'gravity' or k.startswith(('uav.', 'arm.'))


def _uses(node: str, key: str) -> bool:
    """Which shared keys a node declares (what its uam_core objects read)."""
    if _model(key) or key.startswith('rates.'):
        return True
    if node == SIM:
        return key.startswith(('initial.', 'scenario.'))
    if node == CLIK:
        return key.startswith(('helix.', 'clik.'))
    if not key.startswith('control.'):
        return False
    parts = key.split('.')
    loop = parts[2] if len(parts) == 4 and parts[1] in ('stwca', 'pid') else None
    if node == QUAD:
        return loop not in P.ARM_LOOPS
    if node == ARM:
        return (loop in P.ARM_LOOPS or key == 'control.law'
                or key.startswith('control.stwca.') and loop is None)
    return False


def _tunable(node: str, key: str) -> bool:
    """Keys a running node applies live (gains); everything else is structural: read-only."""
    if node == SIM:
        return key in ('scenario.uav_force', 'scenario.uav_force_start')
    if node == CLIK:
        return key.startswith('clik.')
    return (key.startswith('control.')
            and key not in ('control.law', 'control.stwca.discretisation'))


def _py(value):
    """A parameter value as the schema expects it (arrays as lists)."""
    if isinstance(value, (array.array, np.ndarray)):
        return list(value)
    return value


def _short(value) -> str:
    return repr(_py(value))


_ROS_TYPE = {'double': ParameterType.PARAMETER_DOUBLE,
             'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
             'string': ParameterType.PARAMETER_STRING,
             'bool': ParameterType.PARAMETER_BOOL,
             'string_array': ParameterType.PARAMETER_STRING_ARRAY}


def _descriptor(name: str, kind: str, description: str, low, high, read_only: bool,
                constraints: str = '') -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, type=_ROS_TYPE[kind], description=description,
                            read_only=read_only, additional_constraints=constraints)
    if kind in ('double', 'double_array') and low is not None and high is not None:
        # rclpy applies the range to doubles; for arrays it documents the per-element range
        # (checked by the on-set callback).
        d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high),
                                                     step=0.0)]
    return d


def _spec_constraints(spec: P.Spec) -> str:
    c = []
    if spec.kind == 'double_array':
        c.append(f'{spec.size} doubles')
        if spec.low is not None:
            c.append(f'each in [{spec.low}, {spec.high}]')
    elif spec.low is not None:
        c.append(f'in [{spec.low}, {spec.high}]')
    if spec.positive:
        c.append('> 0')
    if spec.choices:
        c.append('one of: ' + ', '.join(spec.choices))
    if spec.home:
        c.append(f'set in {spec.home}')
    return '; '.join(c)


def _check_node_param(name: str, value, np_: NodeParam):
    v = _py(value)
    if np_.kind == 'bool':
        if not isinstance(v, bool):
            raise P.ParamError(f'{name}: expected true or false, got {v!r}')
    elif np_.kind == 'string':
        if not isinstance(v, str):
            raise P.ParamError(f'{name}: expected a string, got {v!r}')
    elif np_.kind == 'string_array':
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
            raise P.ParamError(f'{name}: expected a list of strings, got {v!r}')
    elif np_.kind == 'double':
        v = P.check_value(name, v, P.Spec('double', np_.description, np_.low, np_.high))
    return v


class NodeConfig:
    """Declares a node's parameters from the shared schema and applies live changes.

    ``p`` is the flat {key: value} dict the node's uam_core objects are built from (the
    same keys and types as ``uam_core.params.load``), plus the node's own settings.
    ``on_change(p, keys)`` is called after a successful runtime set, between ticks.
    """

    def __init__(self, node, name: str, on_change: Callable[[dict, set], None] | None = None):
        self.node, self.name = node, name
        self.on_change = on_change
        self.live = False
        self.own = NODE_PARAMS.get(name, {})
        overrides = {k: v.value for k, v in node._parameter_overrides.items()}
        for key, value in overrides.items():
            if (key not in P.ALL_SPECS and key not in _ALL_NODE_PARAMS
                    and key not in _ROS_BUILTIN and not key.startswith('qos_overrides.')):
                raise StartupError(f'{name}: unknown parameter {key} = {_short(value)}'
                                   f'{_from_file(name, key)}')
        law = None
        if _uses(name, 'control.law'):
            if 'control.law' not in overrides:
                raise StartupError(f'{name}: missing parameter control.law (expected in '
                                   f'{P.ALL_SPECS["control.law"].home})')
            law = _py(overrides['control.law'])
        active = P.active_specs(P.ALL_SPECS, law if isinstance(law, str) else None)
        self.specs = {k: s for k, s in active.items() if _uses(name, k)}
        for key, spec in self.specs.items():
            if key not in overrides:
                raise StartupError(f'{name}: missing parameter {key} (expected in {spec.home})')
        # The callback first, so that the values the files give are checked as declared.
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)
        self.p: dict[str, Any] = {}
        order = sorted(self.specs, key=lambda k: k != 'control.law')
        for key in order:
            spec = self.specs[key]
            desc = _descriptor(key, spec.kind, spec.description, spec.low, spec.high,
                               not _tunable(name, key), _spec_constraints(spec))
            self.p[key] = self._declare(key, desc, overrides[key],
                                        lambda v, k=key, s=spec: P.check_value(k, v, s))
        for key, np_ in self.own.items():
            desc = _descriptor(key, np_.kind, np_.description, np_.low, np_.high, np_.read_only)
            value = overrides.get(key, np_.default)
            self.p[key] = self._declare(key, desc, value,
                                        lambda v, k=key, n=np_: _check_node_param(k, v, n),
                                        has_override=key in overrides)
        try:
            P.check_rates(self.p)
            _consistency(self.p)
        except P.ParamError as exc:
            raise StartupError(f'{name}: {exc}') from None
        self.live = True

    def _declare(self, key, desc, value, check, has_override=True):
        # Our own check first, for a precise message (integer for a double, > 0, array
        # element ranges); then rclpy's declare, which runs descriptor and callback checks.
        try:
            check(_py(value))
        except P.ParamError as exc:
            raise StartupError(f'{self.name}: bad parameter {key} = {_short(value)}: '
                               f'{_reason(exc, key)}{_from_file(self.name, key)}') from None
        try:
            self.node.declare_parameter(key, _py(value), desc, ignore_override=not has_override)
        except Exception as exc:  # rclpy's own rejection (range, type)
            raise StartupError(f'{self.name}: bad parameter {key} = {_short(value)}: '
                               f'{_one_line(exc)}{_from_file(self.name, key)}') from None
        return check(_py(self.node.get_parameter(key).value))

    # -- runtime set requests ---------------------------------------------------------
    def _validate(self, params) -> SetParametersResult:
        candidate = dict(self.p)
        for prm in params:
            key = prm.name
            try:
                if key in self.specs:
                    candidate[key] = P.check_value(key, _py(prm.value), self.specs[key])
                elif key in self.own:
                    candidate[key] = _check_node_param(key, prm.value, self.own[key])
            except P.ParamError as exc:
                return SetParametersResult(successful=False,
                                           reason=f'{self.name}: {key} = {_short(prm.value)} '
                                                  f'rejected: {_reason(exc, key)}')
        if self.live:
            try:
                _consistency(candidate)
            except P.ParamError as exc:
                return SetParametersResult(successful=False, reason=f'{self.name}: {exc}')
        return SetParametersResult(successful=True)

    def _applied(self, params) -> None:
        if not self.live:
            return
        changed = set()
        for prm in params:
            key = prm.name
            if key in self.specs:
                self.p[key] = P.check_value(key, _py(prm.value), self.specs[key])
                changed.add(key)
            elif key in self.own:
                self.p[key] = _check_node_param(key, prm.value, self.own[key])
                changed.add(key)
        if changed and self.on_change is not None:
            self.on_change(self.p, changed)
            self.node.get_logger().info('parameters changed: ' + ', '.join(
                f'{k} = {_short(self.p[k])}' for k in sorted(changed)))


def _from_file(node: str, key: str) -> str:
    """' (from FILE)': the last of this process's --params-file files that sets `key` for
    `node` (rclpy keeps no record of where an override came from); '' if none does."""
    argv, found = sys.argv, ''
    for i, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            try:
                if key in P.read_yaml_params(argv[i + 1], node):
                    found = argv[i + 1]
            except P.ParamError:
                pass
    return f' (from {found})' if found else ''


def _consistency(p: dict) -> None:
    """uam_core.params' checks across keys (when this uam_core has them)."""
    check = getattr(P, 'check_consistency', None)
    if check is not None:
        check(p)


def _reason(exc: Exception, key: str) -> str:
    msg = str(exc)
    for prefix in (f'{key}: ',):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    return msg


def _one_line(exc: Exception) -> str:
    return ' '.join(str(exc).split())


# ---------------------------------------------------------------------------------------
# Process entry point shared by the four executables

def main(node_factory: Callable[[], Any], args=None) -> int:
    """Create the node (one-line error and exit 2 if it cannot start), run it, clean up.

    The node object provides ``run()`` (returns when done; spins) and optionally
    ``finish()`` (writes its files). SIGINT/SIGTERM end the spin through rclpy's handlers.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rc = 0
    _scheduling()
    try:
        rclpy.init(args=args)
    except Exception as exc:  # bad --ros-args, unreadable params file
        print(f'{_one_line(exc)}', file=sys.stderr)
        return 2
    node = None
    try:
        node = node_factory()
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except Exception as exc:  # noqa: BLE001 - one line, no traceback, at start-up
        name = getattr(node_factory, 'node_name', 'node')
        print(f'{name}: cannot start: {_one_line(exc)}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    # Objects made at start-up (models, messages, modules) never become garbage: keep the
    # cyclic collector off them, and let it run less often during the loop.
    gc.collect()
    gc.freeze()
    gc.set_threshold(20000, 50, 50)
    published = count_publishes(node)
    try:
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except NodeFailure as exc:
        print(str(exc), file=sys.stderr, flush=True)
        rc = 1
    finally:
        try:
            if hasattr(node, 'finish'):
                node.finish()
        finally:
            # What this node sent, for the recorder's nothing-lost check (`uam run --record`).
            print(f'{node.get_name()}: published {json.dumps(published)}', file=sys.stderr,
                  flush=True)
            node.destroy_node()
            rclpy.try_shutdown()
    return rc


def count_publishes(node, settle: float = 2.0) -> dict[str, int]:
    """Count every publish of the node's publishers, per topic (a dict updated in place).

    Before a publisher's first message it waits (at most `settle` s for the whole node,
    however many publishers it has) until every subscriber
    that discovery has shown this node is matched to it: discovery is not symmetric, and a
    reader known here but not yet matched by the writer would miss the first messages of a
    volatile topic (the recorder did, by 1-4 ticks, before this wait).
    """
    counts: dict[str, int] = {}
    deadline = []  # one settle budget for the whole node, set at its first publish
    for pub in list(node.publishers):
        topic = pub.topic_name
        if topic in ('/rosout', '/parameter_events'):
            continue
        counts.setdefault(topic, 0)

        def counted(msg, _publish=pub.publish, _topic=topic, _pub=pub):
            if counts[_topic] == 0:
                if not deadline:
                    deadline.append(time.monotonic() + settle)
                while (_pub.get_subscription_count() < node.count_subscribers(_topic)
                       and time.monotonic() < deadline[0]):
                    time.sleep(0.002)
            _publish(msg)
            counts[_topic] += 1
        pub.publish = counted
    return counts


def make_executor():
    """The executor of every node: rclpy's EventsExecutor (C++; a fraction of the default
    executor's per-message cost), or SingleThreadedExecutor with UAM_EXECUTOR=single."""
    import os

    kind = os.environ.get('UAM_EXECUTOR', 'events').strip().lower()
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    if kind != 'single':
        raise StartupError(f'UAM_EXECUTOR={kind!r}: expected events or single')
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def spin(node) -> None:
    """Spin a callback-driven node until shutdown (SIGINT/SIGTERM)."""
    ex = make_executor()
    ex.add_node(node)
    context = node.context
    try:
        # spin_once in a loop: rclpy 7.1.5's EventsExecutor.spin() busy-waits here (a full
        # core with no traffic at all) and does not return on shutdown; spin_once blocks,
        # and shutdown wakes it.
        while context.ok():
            ex.spin_once(timeout_sec=0.5)
    finally:
        ex.remove_node(node)


def _scheduling() -> None:
    """UAM_SCHED=batch (what `uam run` sets): SCHED_BATCH for this process and the threads
    it starts. A node woken by a message then does not preempt the one that is publishing,
    which on two cores shortens the lockstep tick by a third (see benchmarks/bench_graph.py).
    """
    import os

    if os.environ.get('UAM_SCHED', '').strip().lower() == 'batch':
        try:
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
        except (AttributeError, OSError):
            pass


# ---------------------------------------------------------------------------------------
# The two controller nodes share everything but the uam_core object and their command.

class ControllerBase:
    """Mixin for a rclpy Node: state + references stamped t_k -> ``core.step`` -> command.

    Subclass provides ``make_core(p, tc)``, ``publish_command(cmd, ns)``, ``republish()``
    and ``loops()`` (its InnerLoop objects, for the K1, K2 trace); the core object provides
    ``step(meas, ref)``, ``set_params(p)`` and ``diagnostics()``.
    """

    def setup_controller(self, name: str) -> None:
        from uam_core.signals import decode_state

        self._decode_state = decode_state
        self.cfg = NodeConfig(self, name, self._on_change)
        p = self.cfg.p
        rate = p['rates.control']
        self.tc = 1.0 / rate  # t_k = k * tc, as in the batch loop
        self.per_ns = period_ns(rate)
        self.core = self.make_core(p, self.tc)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, QOS)
        self.sync = subscribe_inputs(self, name, self._compute, self._resend,
                                     bool(p['timing_file']))
        self.node_label = name
        self.trace: list[tuple] | None = [] if p['trace_file'] else None
        self.last_k = -1
        self.bad_inputs = 0
        self._next_diag = 0.0

    def _on_change(self, p, keys) -> None:
        self.core.set_params(p)  # takes effect at the next tick

    def _compute(self, k: int, msgs: dict) -> None:
        t = k * self.tc
        try:
            _, odom = wire.odom_from_bytes(msgs['odom'])
            # The quadrotor controller takes no joint state: NaN, a use would show at once.
            joints = wire.joints_from_bytes(msgs['joints'])[1] if 'joints' in msgs else NO_JOINTS
            ref = wire.refs_from_bytes(t, msgs.get('base'), msgs.get('arm'))
            meas = self._decode_state(t, odom, joints)
        except ValueError as exc:
            self.bad_inputs += 1
            self.get_logger().error(f'tick {k}: malformed input: {exc}')
            return
        cmd = self.core.step(meas, ref)
        ns = k * self.per_ns
        self.publish_command(cmd, ns)
        self.last_k = k
        if self.trace is not None:
            gains = []
            for loop in self.loops():
                gains += [loop.stw.k1, loop.stw.k2] if loop.law == 'stwca' else [0.0, 0.0]
            self.trace.append((k, np.array(cmd, dtype=float), gains))
        period = self.cfg.p['diagnostics_period']
        if t + 1e-12 >= self._next_diag and self.pub_diag.get_subscription_count():
            self._next_diag = t + period
            diag = self.core.diagnostics()
            diag['inputs'] = self.sync.counts(self.bad_inputs)
            self.pub_diag.publish(wire.diagnostics_bytes(
                T.diagnostics_msg(ns, self.node_label, diag)))

    def _resend(self, k: int) -> None:
        if k == self.last_k:  # the plant re-sent a tick we answered: answer again
            self.republish()

    def run(self) -> None:
        spin(self)

    def finish(self) -> None:
        p = self.cfg.p
        if p['timing_file'] and self.sync.timing is not None:
            save_timing(p['timing_file'], self.sync.timing, ('k', 'ready', 'done'))
        if self.trace is not None:
            n = len(self.trace)
            np.savez(p['trace_file'], k=np.array([r[0] for r in self.trace], dtype=np.int64),
                     command=np.array([r[1] for r in self.trace]).reshape(n, -1),
                     gains=np.array([r[2] for r in self.trace], dtype=float).reshape(n, -1),
                     inputs=json.dumps(self.sync.counts(self.bad_inputs)))
