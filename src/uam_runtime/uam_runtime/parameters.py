"""Parameter declaration of the nodes from uam_core's one schema, and live changes.

One schema, ``uam_core.params`` (ALL_SPECS, active_specs, check_value). A node declares the
keys it uses with a ParameterDescriptor built from each Spec (description,
FloatingPointRange, read_only for structural keys) after registering its on-set callback,
so a bad value from a ``--params-file`` is refused at start-up; :class:`StartupError`
carries the one-line message (node, key, value) that :func:`uam_runtime.process.main`
prints. Nodes' own settings (files, timeouts) are :data:`NODE_PARAMS`.
"""

from __future__ import annotations

import array
import sys
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)

from uam_core import params as uam_params

from .errors import StartupError, one_line
from .interfaces import ARM, CLIK, QUAD, SIM


@dataclass(frozen=True)
class NodeParam:
    """A node's own setting (not in the shared YAML schema): has a default."""

    kind: str  # 'double', 'bool', 'string', 'string_array'
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True


# Node-specific settings, by node. Passed in a node-scoped section of a params file (or
# with -p when the process hosts one node); not part of batch mode. The two controller
# nodes have the same ones.
_CONTROLLER_PARAMS = {
    'timing_file': NodeParam('string', '', 'write per-tick wall times to this .npz'),
    'trace_file': NodeParam('string', '', 'write the command and the K1, K2 of each loop '
                            'of every tick to this .npz at the end (empty: off)'),
    # 10 Hz: sigma, K1, K2 to watch live (the per-tick gains are in the trace file); at 100 Hz
    # its strings cost a recorded composed tick about 12 us
    'diagnostics_period': NodeParam('double', 0.1, 'sim seconds between /uam/diagnostics '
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


def _uses(node: str, key: str) -> bool:
    """Which shared keys a node declares (what its uam_core objects read)."""
    return uam_params.node_uses(node, key)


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


def _spec_constraints(spec: uam_params.Spec) -> str:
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
            raise uam_params.ParamError(f'{name}: expected true or false, got {v!r}')
    elif np_.kind == 'string':
        if not isinstance(v, str):
            raise uam_params.ParamError(f'{name}: expected a string, got {v!r}')
    elif np_.kind == 'string_array':
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
            raise uam_params.ParamError(f'{name}: expected a list of strings, got {v!r}')
    elif np_.kind == 'double':
        v = uam_params.check_value(name, v, uam_params.Spec('double', np_.description,
                                                            np_.low, np_.high))
    return v


class NodeConfig:
    """Declares a node's parameters from the shared schema and applies live changes.

    ``p`` is the flat {key: value} dict the node's uam_core objects are built from (the
    same keys and types as ``uam_core.params.load``), plus the node's own settings.
    ``on_change(p, keys)`` is called after a successful runtime set, between ticks.

    :param node: the rclpy node that declares the parameters.
    :param name: the node's name in the schema (uam_core.params.node_uses).
    :param on_change: called as ``on_change(p, keys)`` after a live change (None: none).
    :raises StartupError: for a parameter value the schema refuses at start-up.
    """

    def __init__(self, node, name: str, on_change: Callable[[dict, set], None] | None = None):
        self.node, self.name = node, name
        self.on_change = on_change
        self.live = False
        self.own = NODE_PARAMS.get(name, {})
        overrides = {k: v.value for k, v in node._parameter_overrides.items()}
        for key, value in overrides.items():
            if (key not in uam_params.ALL_SPECS and key not in _ALL_NODE_PARAMS
                    and key not in _ROS_BUILTIN and not key.startswith('qos_overrides.')):
                raise StartupError(f'{name}: unknown parameter {key} = {_short(value)}'
                                   f'{_from_file(name, key)}')
        law = None
        if _uses(name, 'control.law'):
            if 'control.law' not in overrides:
                raise StartupError(f'{name}: missing parameter control.law (expected in '
                                   f'{uam_params.ALL_SPECS["control.law"].home})')
            law = _py(overrides['control.law'])
        traj = _py(overrides['trajectory']) if _uses(name, 'trajectory') and (
            'trajectory' in overrides) else None  # the selected trajectory's group
        active = uam_params.active_specs(uam_params.ALL_SPECS,
                                         law if isinstance(law, str) else None,
                                         traj if isinstance(traj, str) else None)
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
                                        lambda v, k=key, s=spec: uam_params.check_value(k, v, s))
        for key, np_ in self.own.items():
            desc = _descriptor(key, np_.kind, np_.description, np_.low, np_.high, np_.read_only)
            value = overrides.get(key, np_.default)
            self.p[key] = self._declare(key, desc, value,
                                        lambda v, k=key, n=np_: _check_node_param(k, v, n),
                                        has_override=key in overrides)
        try:
            uam_params.check_rates(self.p)
            _consistency(self.p)
        except uam_params.ParamError as exc:
            raise StartupError(f'{name}: {exc}') from None
        self.live = True

    def _declare(self, key, desc, value, check, has_override=True):
        # Our own check first, for a precise message (integer for a double, > 0, array
        # element ranges); then rclpy's declare, which runs descriptor and callback checks.
        try:
            check(_py(value))
        except uam_params.ParamError as exc:
            raise StartupError(f'{self.name}: bad parameter {key} = {_short(value)}: '
                               f'{_reason(exc, key)}{_from_file(self.name, key)}') from None
        try:
            self.node.declare_parameter(key, _py(value), desc, ignore_override=not has_override)
        except Exception as exc:  # rclpy's own rejection (range, type)
            raise StartupError(f'{self.name}: bad parameter {key} = {_short(value)}: '
                               f'{one_line(exc)}{_from_file(self.name, key)}') from None
        return check(_py(self.node.get_parameter(key).value))

    # -- runtime set requests ---------------------------------------------------------
    def _validate(self, params) -> SetParametersResult:
        candidate = dict(self.p)
        for prm in params:
            key = prm.name
            try:
                if key in self.specs:
                    candidate[key] = uam_params.check_value(key, _py(prm.value), self.specs[key])
                elif key in self.own:
                    candidate[key] = _check_node_param(key, prm.value, self.own[key])
            except uam_params.ParamError as exc:
                return SetParametersResult(successful=False,
                                           reason=f'{self.name}: {key} = {_short(prm.value)} '
                                                  f'rejected: {_reason(exc, key)}')
        if self.live:
            try:
                _consistency(candidate)
            except uam_params.ParamError as exc:
                return SetParametersResult(successful=False, reason=f'{self.name}: {exc}')
        return SetParametersResult(successful=True)

    def _applied(self, params) -> None:
        if not self.live:
            return
        changed = set()
        for prm in params:
            key = prm.name
            if key in self.specs:
                self.p[key] = uam_params.check_value(key, _py(prm.value), self.specs[key])
                changed.add(key)
            elif key in self.own:
                self.p[key] = _check_node_param(key, prm.value, self.own[key])
                changed.add(key)
        if changed and self.on_change is not None:
            self.on_change(self.p, changed)
            self.node.get_logger().info('parameters changed: ' + ', '.join(
                f'{k} = {_short(self.p[k])}' for k in sorted(changed)))


def _from_file(node: str, key: str) -> str:
    """Return where this process's arguments set `key`: ' (from ...)', or ''.

    A `-p key:=value` override (it wins over every file), else the last --params-file
    setting it in `node`'s section or '/**' (rclpy keeps no record of where a value came
    from).
    """
    argv, found = sys.argv, ''
    for i, arg in enumerate(argv[:-1]):
        if arg in ('-p', '--param'):
            # `-p key:=value` (or `-p node:key:=value`) wins over every --params-file
            name = argv[i + 1].partition(':=')[0]
            if name == key or name == f'{node}:{key}':
                return f' (from the command line: {arg} {argv[i + 1]})'
        if arg == '--params-file':
            try:
                if key in uam_params.read_yaml_params(argv[i + 1], node):
                    found = argv[i + 1]
            except uam_params.ParamError:
                pass
    return f' (from {found})' if found else ''


def _consistency(p: dict) -> None:
    """uam_core.params' checks across keys (when this uam_core has them)."""
    check = getattr(uam_params, 'check_consistency', None)
    if check is not None:
        check(p)


def _reason(exc: Exception, key: str) -> str:
    msg = str(exc)
    for prefix in (f'{key}: ',):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    return msg
