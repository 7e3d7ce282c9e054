"""Tests of the Foxglove layout in config/foxglove against what a run records.

The Foxglove layout shipped in config/foxglove (docs/visualization.md): every topic it
names is one a run records, and every plotted field path resolves in a recorded message.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from uam_runtime import topics, visual
from uam_tools import bag

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / 'config' / 'foxglove' / 'uam_layout.json'
RECORDED = set(topics.TOPICS) | set(visual.VISUAL_TOPICS)


def _layout() -> dict:
    return json.loads(LAYOUT.read_text())


def _panels(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node['first']) + _panels(node['second'])


def test_the_layout_is_whole():
    """Every panel has its configuration; the 3D panel shows the robot and the desired path.

    Every panel of the mosaic has its configuration and every configuration is shown;
    the 3D panel is in the world frame with the robot description and the desired path.
    """
    layout = _layout()
    assert sorted(_panels(layout['layout'])) == sorted(layout['configById'])
    (scene,) = [c for k, c in layout['configById'].items() if k.startswith('3D!')]
    assert scene['followTf'] == 'world'
    assert {'/robot_description', topics.TOPIC_DESIRED_PATH} <= {
        t for t, s in scene['topics'].items() if s['visible']}
    assert set(scene['topics']) <= RECORDED


def _resolve(msg, path: str):
    """`msg`'s field at a Foxglove message path such as 'pose.position.x' or 'position[1]'."""
    for part in path.split('.'):
        name, index = re.fullmatch(r'(\w+)(?:\[(\d+)\])?', part).groups()
        msg = getattr(msg, name)
        if index is not None:
            msg = msg[int(index)]
    return msg


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    from uam_core import params
    from uam_core.schedule import Simulation
    from uam_tools.batch_bag import record_batch
    from conftest import CONFIG
    path = tmp_path_factory.mktemp('layout') / 'run.mcap'
    sim = Simulation(params.load(params.config_files(CONFIG, 'nominal', 'stwca')))
    rec = record_batch(sim, path, visual=True)
    sim.run(0.01)
    rec.close()
    return {topic: bag.deserialize(msgtype, data)
            for topic, msgtype, _, data in bag.read_messages(path)}


def test_every_plotted_path_is_a_number_of_a_recorded_message(recorded):
    plots = [c for k, c in _layout()['configById'].items() if k.startswith('Plot!')]
    assert plots
    for plot in plots:
        for series in plot['paths']:
            topic, _, path = series['value'].partition('.')
            assert topic in RECORDED and topic in recorded, series['value']
            assert isinstance(_resolve(recorded[topic], path), float), series['value']
