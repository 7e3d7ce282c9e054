"""A sweep file: what to vary, read, checked and expanded into runs.

A sweep file: what to vary, read, checked against the parameter schema and expanded into
runs, every run validated before any starts.

A spec is a YAML mapping::

    scenarios: [nominal, tip_mass]      # files of config/scenarios (default [nominal])
    controllers: [stwca, pid]           # files of config/controllers (default [stwca])
    params_files: [wind.params.yaml]    # applied after the scenario's (relative to the spec)
    duration: 10.0                      # simulated seconds per run (default: the scenario's)
    grid:                               # the product of the listed values
      scenario.tip_weight: [0.0, 1.0, 2.0, 3.0]
      scenario.uav_force[0]: {linspace: [0.0, 5.0, 6]}   # one element of an array key
    random:                             # `samples` draws, the same draws for every grid point
      samples: 20
      seed: 7
      uniform: {helix.radius: [0.3, 0.8]}                 # low, high
      normal: {scenario.uav_force_start: [5.0, 1.0]}      # mean, standard deviation
    repeats: 1                          # runs per point, seeds seed, seed + 1, ...
    seed: 0                             # first run seed (default 0)
    divergence_bound: 1.0               # m of end-effector position error: beyond, diverged
    metric: pos_rmse                    # what the figures show by default

Any key of the parameter schema (uam_core.params.ALL_SPECS) can be an axis, except
``scenario.name`` and ``control.law`` (they are ``scenarios`` and ``controllers``).
A problem raises :class:`SpecError`: one line naming the spec file, the axis and the value.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uam_core import params as params_mod

from .worker import NUMERIC_METRICS

TOP_KEYS = ('scenarios', 'controllers', 'params_files', 'duration', 'grid', 'random',
            'repeats', 'seed', 'divergence_bound', 'metric')
RANDOM_KEYS = ('samples', 'seed', 'uniform', 'normal')
NOT_AXES = {'scenario.name': 'scenarios', 'control.law': 'controllers'}
SEED_KEY = 'scenario.dryden.seed'  # set from each run's seed unless swept
DEFAULT_BOUND = 1.0  # m


class SpecError(params_mod.ParamError):
    """A bad sweep file: one line naming the file, the entry and the value."""


@dataclass(frozen=True)
class Axis:
    """One swept parameter: ``key`` or ``key[index]`` (an element of an array key)."""

    name: str  # as written in the spec
    key: str  # the schema key
    index: int | None
    kind: str  # 'grid', 'uniform' or 'normal'


@dataclass
class Run:
    """One batch run of the sweep."""

    run_id: str
    scenario: str
    controller: str
    seed: int
    repeat: int
    sample: int | None  # index of the random draw, None without `random`
    values: dict[str, Any]  # axis name -> value
    params: dict = field(repr=False, default_factory=dict)  # validated parameters


@dataclass
class Sweep:
    """A checked spec and its runs."""

    path: Path
    sweep_id: str
    scenarios: list[str]
    controllers: list[str]
    duration: float | None
    axes: list[Axis]
    divergence_bound: float
    metric: str
    runs: list[Run]

    def describe(self) -> dict:
        """What the figures need to know about the sweep (saved as DIR/sweep.json)."""
        return {'sweep_id': self.sweep_id, 'spec': str(self.path), 'metric': self.metric,
                'axes': [{'name': a.name, 'kind': a.kind} for a in self.axes],
                'scenarios': self.scenarios, 'controllers': self.controllers,
                'duration': self.duration, 'runs': len(self.runs)}


def _fail(path: Path, where: str, what: str):
    raise SpecError(f'{path}: {where}: {what}')


def _names(path: Path, doc: dict, key: str, folder: Path) -> list[str]:
    value = doc.get(key, ['nominal' if key == 'scenarios' else 'stwca'])
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        _fail(path, key, f'expected a non-empty list of names, got {value!r}')
    choices = sorted(p.stem for p in folder.glob('*.yaml'))
    for v in value:
        if v not in choices:
            _fail(path, key, f'no such {key[:-1]} {v!r} (choices: {", ".join(choices)})')
    return value


def _number(path: Path, where: str, value: Any, integer: bool = False, low=None) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok and integer and not isinstance(value, int):
        ok = False
    if not ok or not math.isfinite(value) or (low is not None and value < low):
        need = 'an integer' if integer else 'a finite number'
        _fail(path, where, f'expected {need}{f" >= {low}" if low is not None else ""}, '
                           f'got {value!r}')
    return value


_AXIS = re.compile(r'^([A-Za-z0-9_.]+?)(?:\[(\d+)\])?$')


def parse_axis(path: Path, section: str, name: Any, kind: str) -> Axis:
    """Return the axis `name` of `section` checked against the schema.

    :param path: the sweep file, for the message.
    :param section: 'grid', 'random.uniform', ...
    :param name: the axis's key (a schema key, or one element of an array key).
    :param kind: 'grid' or the random distribution.
    :return: the axis.
    :raises SpecError: for a key the schema does not know or cannot vary.
    """
    where = f'{section}.{name}'
    m = _AXIS.match(name) if isinstance(name, str) else None
    if m is None:
        _fail(path, section, f'{name!r} is not a parameter name (dotted, as in the YAML)')
    key, index = m.group(1), None if m.group(2) is None else int(m.group(2))
    spec = params_mod.ALL_SPECS.get(key)
    if spec is None:
        _fail(path, where, 'unknown parameter')
    if key in NOT_AXES:
        _fail(path, where, f'not an axis: list the choices under {NOT_AXES[key]}')
    if index is not None and (spec.kind != 'double_array' or index >= (spec.size or 0)):
        _fail(path, where, f'{key} has no element [{index}] ({spec.kind}'
                           f'{f" of {spec.size}" if spec.size else ""})')
    if kind != 'grid' and not (spec.kind == 'double' or index is not None):
        _fail(path, where, f'random draws need a number, {key} is a {spec.kind}')
    return Axis(name, key, index, kind)


def _grid_values(path: Path, axis: Axis, raw: Any) -> list:
    where = f'grid.{axis.name}'
    if isinstance(raw, dict) and set(raw) == {'linspace'}:
        lin = raw['linspace']
        if (not isinstance(lin, list) or len(lin) != 3
                or not isinstance(lin[2], int) or isinstance(lin[2], bool) or lin[2] < 1):
            _fail(path, where, f'linspace: expected [start, stop, count], got {lin!r}')
        lo = _number(path, where, lin[0])
        hi = _number(path, where, lin[1])
        return [float(x) for x in np.linspace(lo, hi, lin[2])]
    if not isinstance(raw, list) or not raw:
        _fail(path, where, f'expected a non-empty list of values or {{linspace: [start, stop, '
                           f'count]}}, got {raw!r}')
    return list(raw)


def _random_axes(path: Path, rnd: Any) -> tuple[list[Axis], dict[str, list[float]], int]:
    """(axes, axis name -> drawn values, samples) of the `random` section."""
    if not isinstance(rnd, dict):
        _fail(path, 'random', f'expected a mapping, got {rnd!r}')
    for k in rnd:
        if k not in RANDOM_KEYS:
            _fail(path, f'random.{k}', f'unknown entry (expected {", ".join(RANDOM_KEYS)})')
    samples = int(_number(path, 'random.samples', rnd.get('samples'), integer=True, low=1))
    seed = int(_number(path, 'random.seed', rnd.get('seed', 0), integer=True, low=0))
    rng = np.random.default_rng(seed)
    axes, draws = [], {}
    for kind in ('uniform', 'normal'):
        section = rnd.get(kind) or {}
        if not isinstance(section, dict):
            _fail(path, f'random.{kind}', f'expected a mapping of axes, got {section!r}')
        for name, pair in section.items():
            axis = parse_axis(path, f'random.{kind}', name, kind)
            where = f'random.{kind}.{name}'
            what = '[low, high]' if kind == 'uniform' else '[mean, standard deviation]'
            if not isinstance(pair, list) or len(pair) != 2:
                _fail(path, where, f'expected {what}, got {pair!r}')
            a, b = (_number(path, where, x) for x in pair)
            if kind == 'uniform' and not a <= b:
                _fail(path, where, f'low {a} is above high {b}')
            if kind == 'normal' and b < 0:
                _fail(path, where, f'standard deviation {b} is negative')
            x = rng.uniform(a, b, samples) if kind == 'uniform' else rng.normal(a, b, samples)
            axes.append(axis)
            draws[name] = [float(v) for v in x]
    if not axes:
        _fail(path, 'random', 'no axes (give uniform: or normal:)')
    return axes, draws, samples


def load_spec(path: str | Path, config_dir: str | Path) -> Sweep:
    """Read a sweep file and expand and validate every run.

    Every run against the files of ``config_dir`` and the schema, before any starts.

    :param path: the sweep file.
    :param config_dir: the config folder.
    :return: the Sweep and its runs.
    :raises SpecError: one line naming the file, the key and the value.
    """
    path = Path(path)
    try:
        doc = yaml.load(path.read_text(), Loader=params_mod._Loader)
    except FileNotFoundError:
        raise SpecError(f'{path}: file not found') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f'{path}: cannot read ({getattr(exc, "strerror", None) or exc})') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f' line {mark.line + 1}' if mark else ''
        raise SpecError(f'{path}:{line} not valid YAML ({getattr(exc, "problem", exc)})') from None
    if not isinstance(doc, dict):
        raise SpecError(f'{path}: expected a mapping (scenarios, controllers, grid, random, ...)')
    for k in doc:
        if k not in TOP_KEYS:
            _fail(path, str(k), f'unknown entry (expected {", ".join(TOP_KEYS)})')
    config_dir = Path(config_dir)
    scenarios = _names(path, doc, 'scenarios', config_dir / 'scenarios')
    controllers = _names(path, doc, 'controllers', config_dir / 'controllers')
    duration = doc.get('duration')
    if duration is not None:
        duration = float(_number(path, 'duration', duration))
        if duration <= 0:
            _fail(path, 'duration', f'{duration} must be > 0')
    repeats = int(_number(path, 'repeats', doc.get('repeats', 1), integer=True, low=1))
    seed = int(_number(path, 'seed', doc.get('seed', 0), integer=True, low=0))
    bound = float(_number(path, 'divergence_bound', doc.get('divergence_bound', DEFAULT_BOUND)))
    if bound <= 0:
        _fail(path, 'divergence_bound', f'{bound} must be > 0')
    metric = doc.get('metric', 'pos_rmse')
    if metric not in NUMERIC_METRICS:  # what the figures draw: a number
        _fail(path, 'metric', f'{metric!r} is not one of {", ".join(NUMERIC_METRICS)}')
    grid = doc.get('grid') or {}
    if not isinstance(grid, dict):
        _fail(path, 'grid', f'expected a mapping of axes to values, got {grid!r}')
    axes = [parse_axis(path, 'grid', name, 'grid') for name in grid]
    grid_values = [_grid_values(path, a, grid[a.name]) for a in axes]
    draws, samples = {}, None
    if doc.get('random') is not None:
        r_axes, draws, samples = _random_axes(path, doc['random'])
        axes += r_axes
    keys = [a.name for a in axes]
    if len(set(keys)) != len(keys) or len({(a.key, a.index) for a in axes}) != len(axes):
        _fail(path, 'axes', 'a parameter is swept twice')
    extra = _params_files(path, doc.get('params_files', []))
    runs = _expand(path, config_dir, extra, scenarios, controllers, axes, grid_values, draws,
                   samples, repeats, seed)
    sweep_id = _sweep_id(extra, scenarios, controllers, runs, duration, bound)
    return Sweep(path, sweep_id, scenarios, controllers, duration, axes, bound, metric, runs)


def _params_files(path: Path, files) -> list[Path]:
    if isinstance(files, str):
        files = [files]
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        _fail(path, 'params_files', f'expected a list of parameter files, got {files!r}')
    out = [path.parent / f for f in files]
    for f in out:
        if not f.is_file():
            _fail(path, 'params_files', f'{f}: file not found')
    return out


def _expand(path, config_dir, extra, scenarios, controllers, axes, grid_values, draws,
            samples, repeats, seed) -> list[Run]:
    grid_axes = [a for a in axes if a.kind == 'grid']
    random_axes = [a for a in axes if a.kind != 'grid']
    runs = []
    for scen, ctrl in itertools.product(scenarios, controllers):
        try:
            base = params_mod.load(params_mod.config_files(config_dir, scen, ctrl) + extra)
        except params_mod.ParamError as exc:
            raise SpecError(f'{path}: {scen}/{ctrl}: {exc}') from None
        for point in itertools.product(*grid_values):
            for sample in (range(samples) if samples else [None]):
                values = dict(zip((a.name for a in grid_axes), point))
                if sample is not None:
                    values.update({a.name: draws[a.name][sample] for a in random_axes})
                p = dict(base)
                for a in axes:
                    values[a.name] = apply_value(path, p, a, values[a.name], sample)
                _check_run(path, p, values)
                for r in range(repeats):
                    run = Run(f'r{len(runs):05d}', scen, ctrl, seed + r, r, sample, values,
                              dict(p))
                    if SEED_KEY not in values:
                        run.params[SEED_KEY] = float(run.seed)
                    runs.append(run)
    return runs


def apply_value(path: Path, p: dict, axis: Axis, value: Any, sample: int | None = None):
    """Set `axis` to `value` in the parameters `p`, checked by the schema.

    An integer is taken for a double.

    :param path: the sweep file, for the message.
    :param p: the run's parameters (changed).
    :param axis: the axis.
    :param value: its value in this run.
    :param sample: the draw's index of a random axis (for the message).
    :return: the value as set.
    :raises SpecError: naming the axis.
    """
    spec = params_mod.ALL_SPECS[axis.key]
    section = 'grid' if axis.kind == 'grid' else f'random.{axis.kind}'
    at = '' if sample is None else f'sample {sample}: '
    if axis.index is not None:
        spec = params_mod.Spec('double', spec.description, spec.low, spec.high,
                               positive=spec.positive)
    v = value
    if spec.kind == 'double' and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    elif spec.kind == 'double_array' and isinstance(v, list):
        v = [float(x) if isinstance(x, int) and not isinstance(x, bool) else x for x in v]
    try:
        checked = params_mod.check_value(axis.name, v, spec)
    except params_mod.ParamError as exc:
        detail = str(exc).removeprefix(f'{axis.name}: ')
        raise SpecError(f'{path}: {section}.{axis.name}: {at}{detail}') from None
    if axis.index is None:
        p[axis.key] = checked
        return list(checked) if isinstance(checked, tuple) else checked
    arr = list(p[axis.key])
    arr[axis.index] = checked
    p[axis.key] = tuple(arr)
    return checked


def _check_run(path: Path, p: dict, values: dict) -> None:
    """Run the checks across keys for one set of values.

    Checks across keys (rates that divide, a physical arm, a disturbance that can be
    built) for one set of values.
    """
    from uam_core.disturbance import Disturbance
    try:
        params_mod.check_rates(p)
        params_mod.check_consistency(p)
        Disturbance(p)  # the disturbance's own checks (turbulence needs a mean wind)
    except params_mod.ParamError as exc:
        point = ', '.join(f'{k}={v}' for k, v in values.items())
        raise SpecError(f'{path}: run with {point}: {exc}') from None


def _sweep_id(extra, scenarios, controllers, runs, duration, bound) -> str:
    """Return 12 hex digits naming the set of runs (the same spec and files: the same id)."""
    body = json.dumps({'scenarios': scenarios, 'controllers': controllers,
                       'params_files': [f.read_text() for f in extra],
                       'duration': duration, 'bound': bound,
                       'runs': [(r.run_id, r.scenario, r.controller, r.seed, r.values)
                                for r in runs]}, sort_keys=True, default=str)
    return hashlib.sha256(body.encode()).hexdigest()[:12]
