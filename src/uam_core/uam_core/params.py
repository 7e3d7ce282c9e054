"""Parameters: one schema for the YAML files, the nodes' declared parameters and batch mode.

The YAML files are in ROS 2 ``ros__parameters`` form, so a node started with
``--params-file`` and batch mode read the very same files. Every key is required (the YAML
is the one source of truth; there are no hidden defaults in code), and each is checked for
type, finiteness and range. A problem raises :class:`ParamError` with one line naming the
file and the key.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Iterable

from .param_files import config_files  # noqa: F401 - (the files of a run: params.config_files)
from .param_files import (MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, ParamError, _Loader,  # noqa: F401,E501
                          YamlBoundError, parse_yaml, read_text_file)


from .spec_groups import (LAWS, TRAJECTORIES, TRAJECTORY_SPECS, Spec, array,  # noqa: F401
                          check_waypoints, double, implicit_stw_specs)


_UAM = 'config/uam.yaml'
_MISSION = 'config/mission.yaml'
_CTRL = 'config/controllers/<law>.yaml'
_SCEN = 'config/scenarios/<scenario>.yaml'

MODEL_SPECS: dict[str, Spec] = {
    'gravity': double('gravitational acceleration along world -z [m/s^2]', 0.0, 100.0, _UAM),
    'uav.mass': double('UAV mass [kg]', 0.0, 1e3, _UAM, positive=True),
    'uav.inertia': array('UAV inertia diag(Ixx, Iyy, Izz) [kg m^2]', 3, 1e-9, 1e3, _UAM),
    'uav.rotor_arm_length': double('rotor distance from the centre of mass [m]', 0.0, 10.0, _UAM,
                                   positive=True),
    'uav.thrust_coefficient': double('rotor thrust coefficient b [N s^2]', 0.0, 1.0, _UAM,
                                     positive=True),
    'uav.drag_coefficient': double('rotor drag coefficient d [N m s^2]', 0.0, 1.0, _UAM,
                                   positive=True),
    'uav.rotor_speed_min': double('lowest rotor speed [rad/s]', 0.0, 1e5, _UAM),
    'uav.rotor_speed_max': double('highest rotor speed [rad/s]', 0.0, 1e5, _UAM, positive=True),
    'uav.motor_time_constant': double('first-order motor lag [s], 0 = none', 0.0, 10.0, _UAM),
    'arm.base_offset': array('joint 1 position in the UAV body frame [m]', 3, -10.0, 10.0, _UAM),
    'arm.joint1_axis': array('joint 1 axis in the UAV body frame', 3, -1.0, 1.0, _UAM),
    'arm.joint2_axis': array('joint 2 axis in the link 1 frame', 3, -1.0, 1.0, _UAM),
    'arm.link_direction': array('direction of each link in its own frame', 3, -1.0, 1.0, _UAM),
    'arm.link_mass': double('mass of each link [kg]', 0.0, 100.0, _UAM, positive=True),
    'arm.link_length': double('length of each link [m]', 0.0, 10.0, _UAM, positive=True),
    'arm.link_inertia_joint': double('link inertia about its joint [kg m^2]', 0.0, 100.0, _UAM,
                                     positive=True),
    'arm.link_inertia_axial': double('link inertia about its own axis [kg m^2]', 0.0, 100.0, _UAM),
}

MISSION_SPECS: dict[str, Spec] = {
    'rates.physics': double('physics rate, RK4 steps per second [Hz]', 1.0, 1e6, _MISSION),
    'rates.control': double('control rate of CLIK and controllers [Hz]', 1.0, 1e6, _MISSION),
    'initial.position': array('initial UAV hover position [m]', 3, -1e4, 1e4, _MISSION),
    'initial.yaw': double('initial UAV yaw [rad]', -math.pi, math.pi, _MISSION),
    'helix.radius': double('helix radius [m]', 0.0, 100.0, _MISSION),
    'helix.period': double('time per turn once ramped up [s]', 0.0, 1e4, _MISSION, positive=True),
    'helix.climb_rate': double('vertical speed once ramped up [m/s]', -10.0, 10.0, _MISSION),
    'helix.ramp_time': double('duration of the smooth start [s]', 0.0, 1e3, _MISSION),
    'helix.roll_amplitude': double('end-effector roll amplitude [rad]', 0.0, 1.2, _MISSION),
    'helix.pitch_amplitude': double('end-effector pitch amplitude [rad]', 0.0, 1.2, _MISSION),
    'helix.yaw_amplitude': double('end-effector yaw amplitude [rad]', 0.0, math.pi, _MISSION),
    **TRAJECTORY_SPECS,  # 'trajectory' selects; the others in config/trajectories/
    'clik.gain': array('CLIK gain K of eq. 21, diagonal [1/s]', 6, 0.0, 1e4, _MISSION),
    'clik.damping': double('damping of the least-squares inverse of J_zeta', 0.0, 10.0, _MISSION,
                           positive=True),
    'clik.acceleration_filter': double('filter time constant on zeta_r_ddot [s]', 0.0, 10.0,
                                       _MISSION),
    'clik.rate_filter': double('low-pass time constant on the measured theta_dot, phi_dot of '
                               'the J_beta term of eq. 21 [s], 0 = off', 0.0, 10.0, _MISSION),
}

SCENARIO_SPECS: dict[str, Spec] = {
    'scenario.name': Spec('string', 'scenario name', home=_SCEN),
    'scenario.duration': double('simulated duration [s]', 0.0, 1e6, _SCEN, positive=True),
    'scenario.plant': Spec('string', 'plant model', choices=('multibody', 'paper'), home=_SCEN),
    'scenario.uav_force': array('external force on the UAV, world frame [N]', 3, -1e3, 1e3, _SCEN),
    'scenario.uav_force_start': double('time the UAV force starts [s]', 0.0, 1e6, _SCEN),
    'scenario.tip_weight': double('payload weight at the end effector [N]', 0.0, 1e3, _SCEN),
    'scenario.tip_weight_start': double('time the payload is picked up, at rest [s] (0: carried '
                                        'from the start)', 0.0, 1e6, _SCEN),
    # further disturbances (uam_core/disturbance.py); zero amplitudes and intensities = off
    'scenario.sine_force.amplitude': array('sinusoidal force on the UAV, world frame [N]', 3,
                                           -1e3, 1e3, _SCEN),
    'scenario.sine_force.frequency': double('frequency of the sinusoidal force [Hz]', 0.0, 1e3,
                                            _SCEN),
    'scenario.sine_force.start': double('time the sinusoidal force starts [s]', 0.0, 1e6, _SCEN),
    'scenario.wind.speed': double('mean wind along world x [m/s]; carries the Dryden turbulence',
                                  0.0, 100.0, _SCEN),
    'scenario.wind.drag_coefficient': double('wind force on the UAV F = k |w| w: k [N s^2/m^2], '
                                             '0 = none', 0.0, 100.0, _SCEN),
    'scenario.wind.start': double('time the wind (mean, turbulence, gust) starts [s]', 0.0, 1e6,
                                  _SCEN),
    'scenario.dryden.intensity': array('Dryden intensities sigma_u, sigma_v, sigma_w [m/s], '
                                       '0 = off', 3, 0.0, 100.0, _SCEN),
    'scenario.dryden.scale_length': array('Dryden scale lengths L_u, L_v, L_w [m]', 3, 1e-3, 1e5,
                                          _SCEN),
    'scenario.dryden.seed': double('seed of the turbulence, a whole number', 0.0, 2.0 ** 53,
                                   _SCEN),
    'scenario.gust.amplitude': array('peak wind of the 1-cosine gust, world frame [m/s]', 3,
                                     -100.0, 100.0, _SCEN),
    'scenario.gust.start': double('time the 1-cosine gust starts [s]', 0.0, 1e6, _SCEN),
    'scenario.gust.length': double('duration of the 1-cosine gust [s]', 0.0, 1e4, _SCEN,
                                   positive=True),
}

QUAD_LOOPS = ('z', 'roll', 'pitch', 'yaw')
ARM_LOOPS = ('q1', 'q2')


def _control_specs() -> dict[str, Spec]:
    specs = {
        'control.law': Spec('string', 'control law of the inner loops and the arm',
                            choices=LAWS, home=_CTRL),
        'control.attitude_reference_filter': double(
            'time constant of the filtered derivative of phi_d, theta_d [s]', 0.0, 10.0, _CTRL),
        'control.mass_model': Spec('string', 'mass of eqs. 22 and 28: UAV and arm links, or '
                                   'the UAV alone', choices=('uav_and_links', 'uav'), home=_CTRL),
        'control.thrust_filter': double('low-pass time constant on the U1 that eq. 22 divides by '
                                        '[s], 0 = off', 0.0, 10.0, _CTRL),
        'control.pid.feedforward': Spec(
            'string', 'PID baseline: none (plain feedback) or full (reference accelerations '
            'and the gyroscopic terms of eqs. 31-33, as STWCA has)', choices=('none', 'full'),
            home=_CTRL),
    }
    for ax in ('x', 'y'):
        for g in ('kp', 'ki', 'kd'):
            specs[f'control.outer.{ax}.{g}'] = double(f'outer PID {g} on {ax} (eqs. 23-24)',
                                                      0.0, 1e5, _CTRL)
    for loop in QUAD_LOOPS + ARM_LOOPS:
        for g in ('kp', 'ki', 'kd'):
            specs[f'control.pid.{loop}.{g}'] = double(f'PID {g} of the {loop} loop (Table I)',
                                                      0.0, 1e5, _CTRL)
        specs[f'control.stwca.{loop}.lambda'] = double(
            f'sliding surface slope of {loop} (eq. 25)', 0.0, 1e5, _CTRL, positive=True)
        specs[f'control.stwca.{loop}.k1_0'] = double(f'initial K1 of {loop}', 0.0, 1e6, _CTRL)
        specs[f'control.stwca.{loop}.k2_0'] = double(f'initial K2 of {loop}', 0.0, 1e6, _CTRL)
        specs[f'control.stwca.{loop}.alpha'] = double(
            f'adaptation rate alpha of {loop} (eqs. 38-39)', 0.0, 1e7, _CTRL)
        specs[f'control.stwca.{loop}.epsilon'] = double(
            f'accuracy band epsilon of {loop} (eqs. 38-39)', 0.0, 1e3, _CTRL, positive=True)
        specs[f'control.stwca.{loop}.tau'] = double(
            f'differentiator time constant for sigma_dot of {loop} (eq. 40) [s]', 0.0, 10.0,
            _CTRL)
    for loop in QUAD_LOOPS + ARM_LOOPS:
        specs.update(implicit_stw_specs(loop))
    specs['control.stwca.gain_floor'] = double('lower bound on K1, K2 (0 = off)', 0.0, 1e6, _CTRL)
    specs['control.stwca.gain_ceiling'] = double('upper bound on K1, K2 (0 = off)', 0.0, 1e7,
                                                 _CTRL)
    specs['control.stwca.discretisation'] = Spec(
        'string', 'super-twisting discretisation', choices=('explicit', 'implicit'), home=_CTRL)
    return specs


CONTROL_SPECS = _control_specs()
ALL_SPECS: dict[str, Spec] = {**MODEL_SPECS, **MISSION_SPECS, **SCENARIO_SPECS, **CONTROL_SPECS}


def active_specs(specs: dict[str, Spec], law: str | None,
                 trajectory: str | None = None) -> dict[str, Spec]:
    """The specs in force: only the selected control law's and trajectory's groups.

    :param specs: the specs to choose from.
    :param law: ``control.law`` (None or unknown: no law's gain group).
    :param trajectory: ``trajectory`` (None or unknown: no trajectory's group).
    :return: the specs of ``specs`` outside every other law's and trajectory's group.
    """
    others = tuple(f'control.{name}.' for name in LAWS if name != law)
    others += tuple(f'{name}.' for name in TRAJECTORIES if name != trajectory)
    return {k: s for k, s in specs.items() if not k.startswith(others)}


# ---------------------------------------------------------------------------------------
# Reading YAML in ros__parameters form


def _flatten(tree: dict, prefix: str = '') -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1}; a key given both nested and dotted is an error."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        items = _flatten(value, name + '.').items() if isinstance(value, dict) else (
            (name, value),)
        for k, v in items:
            if k in flat:
                raise ParamError(f'{k}: given twice (nested and dotted)')
            flat[k] = v
    return flat


def _section(node) -> str | None:
    """Return the node a section addresses, or None for every node.

    Its last name ('/ns/sim_node', '/**/sim_node' -> 'sim_node'); None for '/**', '**',
    '/*'.
    """
    last = str(node).rstrip('/').rsplit('/', 1)[-1]
    return None if last in ('**', '*', '') else last


# The nodes a parameter file may address by name (besides /** for all of them).
NODE_NAMES = ('sim_node', 'clik_node', 'quad_controller', 'arm_controller', 'recorder')
_SIM, _CLIK, _QUAD, _ARM = NODE_NAMES[:4]


def node_uses(node: str, key: str) -> bool:
    """Return whether the node ``node`` reads the schema key ``key``.

    What its uam_core blocks use; the nodes declare exactly these.

    :param node: the node's name (``sim_node``, ``clik_node``, ...).
    :param key: the schema key.
    :return: True if that node declares and reads the key.
    """
    if key == 'gravity' or key.startswith(('uav.', 'arm.', 'rates.')):
        return True
    if node == _SIM:
        return key.startswith(('initial.', 'scenario.'))
    if node == _CLIK:
        return key == 'trajectory' or key.startswith(('clik.', *(f'{t}.' for t in TRAJECTORIES)))
    if not key.startswith('control.'):
        return False
    parts = key.split('.')
    loop = parts[2] if len(parts) == 4 and parts[1] in LAWS else None
    if node == _QUAD:
        return loop not in ARM_LOOPS
    if node == _ARM:
        return (loop in ARM_LOOPS or key == 'control.law'
                or key.startswith('control.stwca.') and loop is None)
    return False


def _check_node_section(where: str, node: str, node_key: str, key: str) -> None:
    """Refuse a schema key in a node-named section unless that node alone reads it.

    Batch mode computes every block from one set of values, and the graph's nodes would
    otherwise fly different models or gains (a section for quad_controller with uav.mass,
    say).
    """
    if key not in ALL_SPECS:
        return  # the node's own settings (command_timeout, ...): its own to check
    readers = [n for n in NODE_NAMES[:4] if node_uses(n, key)]
    if readers != [node_key]:
        raise ParamError(f'{where}: {node}: {key} is read by {", ".join(readers) or "no node"}'
                         f': set it under /** (a value for {node_key} alone would make the '
                         f'graph\'s nodes disagree, and batch mode could not follow)')


def read_yaml_params(path: str | Path, node_name: str | None = None) -> dict[str, tuple[Any, str]]:
    """Flat {key: (value, file)} of the parameters a node would get from one file.

    Entries under ``/**`` apply to every node; entries under a node's name (``name`` or
    ``/name``) only to that node, as in ROS 2, and only keys that node alone reads (batch
    mode and the graph then agree; :func:`node_uses`), or ParamError.

    :param path: the parameter file.
    :param node_name: the node whose own sections apply (None: only ``/**``).
    :return: {key: (value, the file)}.
    :raises ParamError: for a file that cannot be read or parsed, or a key out of place.
    """
    path = Path(path)
    where = str(path)
    doc = parse_yaml(read_text_file(path), where)
    if not isinstance(doc, dict):
        raise ParamError(f'{where}: expected a mapping of node names to ros__parameters')
    out: dict[str, tuple[Any, str]] = {}
    for node, body in doc.items():
        node_key = _section(node)
        if node_key is not None and node_key not in NODE_NAMES:
            raise ParamError(f'{where}: {node}: unknown node (expected /** or one of '
                             f'{", ".join(NODE_NAMES)})')
        if node_key is not None and node_name is not None and node_key != node_name:
            continue
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ParamError(f'{where}: {node}: expected a "ros__parameters" mapping')
        params = body['ros__parameters']
        if not isinstance(params, dict):
            raise ParamError(f'{where}: {node}.ros__parameters: expected a mapping')
        try:
            flat = _flatten(params)
        except ParamError as exc:
            raise ParamError(f'{where}: {node}: {exc}') from None
        for key, value in flat.items():
            if node_key is not None:
                _check_node_section(where, node, node_key, key)
            out[key] = (value, where)
    return out


def check_value(key: str, value: Any, spec: Spec) -> Any:
    """Return the value converted to its Python type, or raise ParamError (no location).

    :param key: the schema key (for the message).
    :param value: the value as read.
    :param spec: the key's spec.
    :return: the value as a float, a list of floats or a string.
    :raises ParamError: for a value of the wrong type, size or range.
    """
    if spec.kind == 'string':
        if not isinstance(value, str):
            raise ParamError(f'{key}: expected a string, got {value!r}')
        if spec.choices and value not in spec.choices:
            raise ParamError(f'{key}: {value!r} is not one of {", ".join(spec.choices)}')
        return value
    if spec.kind == 'double':
        return _check_double(key, value, spec)
    if spec.kind == 'double_array':
        if not isinstance(value, (list, tuple)):
            raise ParamError(f'{key}: expected a list of {spec.size} doubles, got {value!r}')
        if spec.size is not None and len(value) != spec.size:
            raise ParamError(f'{key}: expected {spec.size} values, got {len(value)}')
        return tuple(_check_double(f'{key}[{i}]', v, spec) for i, v in enumerate(value))
    raise AssertionError(spec.kind)


def _check_double(key: str, value: Any, spec: Spec) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(f'{key}: expected a double, got {value!r}')
    if isinstance(value, int):
        # ROS 2 refuses an integer for a double parameter at declare time; say so here too.
        raise ParamError(f'{key}: expected a double, got the integer {value} (write {value}.0)')
    if not math.isfinite(value):
        raise ParamError(f'{key}: value {value} is not finite')
    if spec.positive and value <= 0.0:
        raise ParamError(f'{key}: value {value} must be > 0')
    if (spec.low is not None and value < spec.low) or (
            spec.high is not None and value > spec.high):
        raise ParamError(f'{key}: value {value} is out of range [{spec.low}, {spec.high}]')
    return float(value)


def load(paths: Iterable[str | Path], node_name: str | None = None,
         specs: dict[str, Spec] | None = None, strict_unknown: bool = True,
         node_setting: Callable[[str], bool] | None = None) -> dict[str, Any]:
    """Load and validate parameter files (later files override earlier ones).

    :param paths: the files, in override order.
    :param node_name: whose node-named sections apply (None: every section).
    :param specs: the schema to check against (default ALL_SPECS).
    :param strict_unknown: refuse a key the schema does not know.
    :param node_setting: a key for which it is true is a node's own setting (not the
        schema's, as ``command_timeout``): accepted and left out of the values, for the
        caller to check (``uam run`` checks the nodes' files before they start).
    :return: the flat {key: value} of every active spec.
    :raises ParamError: naming the file and key of the first problem: unknown key, wrong
        type, non-finite or out-of-range value, missing key, rates that do not divide,
        values that together describe no vehicle (:func:`check_consistency`).
    """
    paths = [Path(p) for p in paths]
    values, raw = _values(paths, node_name, specs, strict_unknown, node_setting)
    check_rates(values, raw, paths)
    check_consistency(values, raw, paths)
    return values


def check_model(paths: Iterable[str | Path], node_name: str | None = None) -> None:
    """Run the checks across keys of the files a node would read, before it starts.

    The checks of check_consistency (a model that cannot fly), for a command line to
    refuse the files before it starts the nodes. Files whose values fail their own checks
    are left alone: the node that reads a value says what is wrong with it, naming
    itself, the key and the file.

    :param paths: the parameter files, in override order.
    :param node_name: whose sections apply (None: only ``/**``).
    :raises ParamError: naming the file of the key at fault.
    """
    paths = [Path(p) for p in paths]
    try:
        values, raw = _values(paths, node_name, None, False)
    except ParamError:
        return
    check_consistency(values, raw, paths)


def _values(paths, node_name, specs, strict_unknown, node_setting=None):
    """Return ({key: checked value}, {key: (raw value, file)}) of the files.

    Each value is checked alone (type, range, missing keys); ``node_setting`` as in
    :func:`load`.
    """
    specs = ALL_SPECS if specs is None else specs
    raw: dict[str, tuple[Any, str]] = {}
    paths = [Path(p) for p in paths]
    for path in paths:
        raw.update(read_yaml_params(path, node_name))
    law_entry = raw.get('control.law')
    law = law_entry[0] if law_entry else None
    if 'control.law' in specs and law_entry is not None:
        try:
            check_value('control.law', law, specs['control.law'])
        except ParamError as exc:
            raise ParamError(f'{law_entry[1]}: {exc}') from None
    traj_entry = raw.get('trajectory')
    traj = traj_entry[0] if traj_entry else None
    active = active_specs(specs, law if isinstance(law, str) else None,
                          traj if isinstance(traj, str) else None)
    values: dict[str, Any] = {}
    for key, (value, where) in raw.items():
        spec = active.get(key)
        if spec is None:
            if (strict_unknown and key not in ALL_SPECS
                    and not (node_setting is not None and node_setting(key))):
                group = sorted(k for k in ALL_SPECS if k.startswith(key + '.'))
                if group:  # `helix: 5.0`: a group's name given a value
                    more = ', ...' if len(group) > 3 else ''
                    raise ParamError(f'{where}: {key}: a group of parameters '
                                     f'({", ".join(group[:3])}{more}), not a value')
                raise ParamError(f'{where}: {key}: unknown parameter')
            continue
        try:
            values[key] = check_value(key, value, spec)
        except ParamError as exc:
            raise ParamError(f'{where}: {exc}') from None
    names = ', '.join(str(p) for p in paths) or '(no files)'
    for key, spec in active.items():
        if key not in values:
            raise ParamError(f'{names}: missing key {key} (expected in {spec.home})')
    return values, raw


def _blame(raw: dict[str, tuple[Any, str]] | None, paths: Iterable[str | Path] | None):
    """Return where(*keys): ``'FILE: '`` of the file that set the conflicting values.

    Of the files that set ``keys``, the last in override order (``paths``): the values
    of one file agree with each other, so the conflict comes from the file that overrode
    one of them (a ``--params-file`` read after config/uam.yaml). Without ``paths``, the
    file of the first key; '' when no file set any of them.
    """
    rank = {str(p): i for i, p in enumerate(paths or ())}

    def where(*keys: str) -> str:
        files = [raw[k][1] for k in keys if raw and k in raw]
        if not files:
            return ''
        return (max(files, key=lambda f: rank.get(f, -1)) if rank else files[0]) + ': '
    return where


def check_consistency(values: dict[str, Any], raw: dict[str, tuple[Any, str]] | None = None,
                      paths: Iterable[str | Path] | None = None) -> None:
    """Checks across keys: each value alone can be in range and the set still unphysical.

    :param values: the checked values.
    :param raw: {key: (value, file)} as read (for the file to name; None: no file named).
    :param paths: the files in override order: a conflict names the last of the files
        that set the keys in conflict (the one that made it).
    :raises ParamError: one line naming that file and the keys.
    """
    where = _blame(raw, paths)
    lo, hi = values.get('uav.rotor_speed_min'), values.get('uav.rotor_speed_max')
    if lo is not None and hi is not None and lo > hi:
        at = where('uav.rotor_speed_min', 'uav.rotor_speed_max')
        raise ParamError(f'{at}uav.rotor_speed_min: {lo} is above uav.rotor_speed_max {hi}')
    if all(k in values for k in ('arm.link_inertia_joint', 'arm.link_mass', 'arm.link_length')):
        m, L = values['arm.link_mass'], values['arm.link_length']
        if values['arm.link_inertia_joint'] <= m * (L / 2.0) ** 2:
            at = where('arm.link_inertia_joint', 'arm.link_mass', 'arm.link_length')
            raise ParamError(f'{at}arm.link_inertia_joint: '
                             f'{values["arm.link_inertia_joint"]} must exceed m (L/2)^2 = '
                             f'{m * (L / 2.0) ** 2:.6g} (the inertia about the joint of a link '
                             f'whose centre of mass is at L/2)')
    _check_inertia(values, where)
    _check_lift(values, where)
    problem = check_waypoints(values, where)
    if problem:
        raise ParamError(problem)


def _check_inertia(values: dict[str, Any], where) -> None:
    """Refuse principal moments that break the triangle inequality of a rigid body.

    Each at most the sum of the other two: a flat plate is the limit.
    """
    inertia = values.get('uav.inertia')
    if inertia is None:
        return
    for i, name in enumerate('xyz'):
        others = sum(inertia) - inertia[i]
        if inertia[i] > others * (1.0 + 1e-9):
            raise ParamError(f'{where("uav.inertia")}uav.inertia: I{name}{name} = '
                             f'{inertia[i]:g} exceeds the sum of the other two ({others:g}): '
                             'no rigid body has these principal moments')


def _check_lift(values: dict[str, Any], where) -> None:
    """Refuse a vehicle that the four rotors at full speed cannot carry.

    b w_max^2 each (thrust = b Omega^2) against the weight of the UAV, the two links and
    the payload (when the values hold scenario.tip_weight). Otherwise the vehicle cannot
    hover, whatever the control.
    """
    need = ('gravity', 'uav.mass', 'uav.thrust_coefficient', 'uav.rotor_speed_max')
    if not all(k in values for k in need):
        return
    thrust = 4.0 * values['uav.thrust_coefficient'] * values['uav.rotor_speed_max'] ** 2
    # the keys of the weight and of the thrust per rotor speed squared
    lift_keys = ('uav.mass', 'arm.link_mass', 'gravity', 'scenario.tip_weight',
                 'uav.thrust_coefficient')
    g = values['gravity']
    mass = values['uav.mass'] + 2.0 * values.get('arm.link_mass', 0.0)
    weight = mass * g + values.get('scenario.tip_weight', 0.0)
    if thrust > weight and values.get('uav.rotor_speed_min', 0.0) > 0.0:
        least = 4.0 * values['uav.thrust_coefficient'] * values['uav.rotor_speed_min'] ** 2
        if least >= weight:
            at = where('uav.rotor_speed_min', *lift_keys)
            raise ParamError(
                f'{at}uav.rotor_speed_min: the rotors at their '
                f'lowest speed push {least:.6g} N, not below the weight {weight:.6g} N: the '
                'vehicle could neither hover nor descend')
    if thrust <= weight:
        payload = (f' + tip weight {values["scenario.tip_weight"]:g} N'
                   if values.get('scenario.tip_weight') else '')
        at = where(*lift_keys, 'uav.rotor_speed_max')
        raise ParamError(
            f'{at}the rotors cannot lift the vehicle: maximum thrust 4 b '
            f'w_max^2 = 4 x {values["uav.thrust_coefficient"]:g} x '
            f'{values["uav.rotor_speed_max"]:g}^2 = {thrust:.6g} N is not above the weight '
            f'{weight:.6g} N ({mass:g} kg x {g:g} m/s^2{payload}; uav.mass, arm.link_mass, '
            f'uav.thrust_coefficient, uav.rotor_speed_max)')


def check_rates(values: dict[str, Any], raw: dict[str, tuple[Any, str]] | None = None,
                paths: Iterable[str | Path] | None = None) -> None:
    """Refuse a control period that is not a whole number of physics steps.

    Tc = n h (docs/design.md section 6).

    :param values: the checked values; ``raw`` and ``paths`` as in
        :func:`check_consistency` (the file named).
    :param raw: {key: (value, file)} as read, to name the file (None: no file named).
    :param paths: the files read, in override order.
    :raises ParamError: one line naming the file that set the rates in conflict.
    """
    if 'rates.physics' not in values or 'rates.control' not in values:
        return
    where = _blame(raw, paths)('rates.control', 'rates.physics')
    ratio = substeps(values['rates.physics'], values['rates.control'])
    if ratio is None:
        raise ParamError(f'{where}rates.control: {values["rates.control"]} Hz does not divide '
                         f'rates.physics {values["rates.physics"]} Hz into whole steps')


def substeps(physics_rate: float, control_rate: float) -> int | None:
    """Physics steps per control period, or None if not a positive integer.

    :param physics_rate: ``rates.physics`` [Hz].
    :param control_rate: ``rates.control`` [Hz].
    :return: the whole number of RK4 steps per control period, or None.
    """
    ratio = physics_rate / control_rate
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        return None
    return n
