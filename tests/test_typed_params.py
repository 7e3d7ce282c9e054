"""The typed parameter objects of a run, the one model its blocks share, no import cycle.

Issue 13: the mission's and the scenario's parameters are gathered once into frozen objects
(uam_core.mission, uam_core.scenario, the trajectories' own in uam_core.trajectory) that
the blocks read; Simulation builds one nominal model and hands it to CLIK, the arm's
controller and its kinematics, each with its own workspace; and no module of src/ imports
itself back through others (the vehicle's parameters live in uam_core.physical, which
both uam_core.model and uam_core.urdf read).
"""

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from uam_core import params
from uam_core.disturbance import Disturbance
from uam_core.mission import MissionParams
from uam_core.scenario import ScenarioParams
from uam_core.schedule import Simulation
from uam_core.trajectory import (Helix, HelixParams, Lemniscate, LemniscateParams,
                                 PickAndPlace, PickAndPlaceParams, make_trajectory)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'


def _load(scenario='nominal', controller='stwca', trajectory=None, extra=()):
    return params.load([*params.config_files(CONFIG, scenario, controller, trajectory),
                        *extra])


# -- import cycles --------------------------------------------------------------------

def _module_graph(src: Path) -> dict[str, set[str]]:
    """{module: the modules of src/ it imports}, every import (also inside functions)."""
    files = {}
    for init in src.glob('*/*/__init__.py'):
        top = init.parent
        for f in top.rglob('*.py'):
            parts = list(f.relative_to(top.parent).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            files['.'.join(parts)] = f
    graph = {}
    for name, f in files.items():
        package = name if f.name == '__init__.py' else name.rpartition('.')[0]
        found = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split('.')[:len(package.split('.')) - node.level + 1]
                    module = '.'.join(base + ([node.module] if node.module else []))
                else:
                    module = node.module
                found.add(module)
                found.update(f'{module}.{a.name}' for a in node.names)
        graph[name] = {m for m in found if m in files and m != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_module_of_src_imports_itself_back():
    graph = _module_graph(ROOT / 'src')
    assert 'uam_core.physical' in graph['uam_core.urdf']
    assert 'uam_core.model' not in graph['uam_core.urdf']
    assert _cycles(graph) == []


def test_the_cycle_check_finds_a_cycle(tmp_path):
    """The check is not blind: the cycle model.py <-> urdf.py had is found."""
    pkg = tmp_path / 'pkg' / 'pkg'
    pkg.mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'model.py').write_text('from . import urdf\n')
    (pkg / 'urdf.py').write_text('def f():\n    from .model import PhysicalParams\n')
    (pkg / 'other.py').write_text('from pkg import model\n')
    assert _cycles(_module_graph(tmp_path)) == [['pkg.model', 'pkg.urdf']]


def test_physical_params_are_still_importable_from_the_model():
    from uam_core import model, physical
    assert model.PhysicalParams is physical.PhysicalParams
    assert model.UavParams is physical.UavParams and model.ArmParams is physical.ArmParams


# -- typed parameters -------------------------------------------------------------------

@pytest.mark.parametrize('trajectory,kind', [(None, HelixParams),
                                             ('lemniscate', LemniscateParams),
                                             ('pick_and_place', PickAndPlaceParams)])
def test_mission_params_gather_the_checked_values(trajectory, kind):
    p = _load(trajectory=trajectory)
    m = MissionParams.from_params(p)
    assert (m.rates.physics, m.rates.control) == (p['rates.physics'], p['rates.control'])
    assert m.rates.control_period == 1.0 / p['rates.control']
    assert m.initial.position == tuple(p['initial.position'])
    assert m.initial.yaw == p['initial.yaw']
    assert m.trajectory == p['trajectory'] and isinstance(m.path, kind)
    group = p['trajectory']
    for field in dataclasses.fields(kind):
        value = getattr(m.path, field.name)
        assert value == p[f'{group}.{field.name}'] or value == tuple(p[f'{group}.{field.name}'])
    q = m.initial.q()
    assert q.tolist() == [*p['initial.position'], p['initial.yaw'], 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.trajectory = 'helix'


@pytest.mark.parametrize('scenario', ['nominal', 'uav_force_x', 'tip_mass'])
def test_scenario_params_gather_every_scenario_key(scenario):
    p = _load(scenario=scenario, extra=[CONFIG / 'sweeps' / 'wind.params.yaml'])
    s = ScenarioParams.from_params(p)

    def flat(obj, prefix='scenario'):
        for field in dataclasses.fields(obj):
            value = getattr(obj, field.name)
            name = {'sine': 'sine_force'}.get(field.name, field.name)
            if dataclasses.is_dataclass(value):
                yield from flat(value, f'{prefix}.{name}')
            else:
                yield f'{prefix}.{name}', value
    got = dict(flat(s))
    assert set(got) == set(params.SCENARIO_SPECS)  # every key, none twice
    for key, value in got.items():
        assert value == p[key], key
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.sine.frequency = 2.0


@pytest.mark.parametrize('trajectory,cls', [(None, Helix), ('lemniscate', Lemniscate),
                                            ('pick_and_place', PickAndPlace)])
def test_a_trajectory_from_its_typed_params_is_the_one_from_the_keys(trajectory, cls):
    p = _load(trajectory=trajectory)
    a, b = cls(p), make_trajectory(params=MissionParams.from_params(p).path)
    assert type(b) is cls
    kappa0 = np.array([0.1, -0.2, 1.3, 0.01, -0.02, 0.3])
    a.start(kappa0)
    b.start(kappa0)
    for t in (0.0, 0.7, 2.5, 3.1, 11.0, 40.0):
        for x, y in zip(a.sample(t), b.sample(t)):
            assert np.array_equal(x, y), t


def test_a_disturbance_from_its_typed_params_is_the_one_from_the_keys():
    p = _load(scenario='uav_force_x', extra=[CONFIG / 'sweeps' / 'wind.params.yaml'])
    a, b = Disturbance(p), Disturbance(p, ScenarioParams.from_params(p))
    ts = [k * 0.001 for k in range(0, 12000, 37)]
    assert all(np.array_equal(a.sample(t), b.sample(t)) for t in ts)
    assert a.payload_mass == b.payload_mass


def test_make_trajectory_refuses_parameters_of_no_trajectory():
    with pytest.raises(ValueError, match='not those of helix'):
        make_trajectory(params=object())


# -- one model, a workspace per block -------------------------------------------------------

def test_simulation_builds_one_model_and_each_block_its_own_workspace():
    sim = Simulation(_load())
    model = sim.model
    assert sim.clik.kin.model is model and sim.arm.model is model and sim.kin.model is model
    workspaces = [sim.clik.kin._data, sim.arm._data, sim.kin._data, sim.plant._data]
    assert len({id(d) for d in workspaces}) == 4
    assert sim.plant.model is not model  # the plant's model carries the payload
    assert sim.disturbance.scenario is sim.scenario
    assert sim.clik.trajectory.params is sim.mission.path


def test_a_shared_model_gives_the_run_of_models_built_per_block():
    """Sharing changes no number: the same trace as blocks that build their own model."""
    p = _load(scenario='tip_mass', trajectory='lemniscate')
    shared = Simulation(p)
    apart = Simulation(p)
    from uam_core.clik import Clik
    from uam_core.control.computed_torque import ComputedTorque
    from uam_core.kinematics import Kinematics
    from uam_core.model import UamModel
    from uam_core.physical import PhysicalParams
    apart.clik = Clik(p, apart.tc)
    apart.arm = ComputedTorque(p, apart.tc)
    apart._loops = (*apart.quad.inner.values(), *apart.arm.loops)
    apart.kin = Kinematics(UamModel(PhysicalParams.from_params(p)))
    assert apart.clik.kin.model is not apart.arm.model
    shared.run(1.5)
    apart.run(1.5)
    a, b = shared.trace.arrays(), apart.trace.arrays()
    for key in a:
        assert np.array_equal(a[key], b[key]), key
