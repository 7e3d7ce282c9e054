"""Shared fixtures: the repository's config files loaded for a scenario and controller."""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for pkg in ('uam_core', 'uam_tools'):
    path = str(ROOT / 'src' / pkg)
    if path not in sys.path:
        sys.path.insert(0, path)

# Any test that starts ROS processes inherits loopback-only discovery (DESIGN.md section 4).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

CONFIG = ROOT / 'config'


@pytest.fixture
def load():
    from uam_core import params

    def _load(scenario='nominal', controller='stwca', **overrides):
        p = params.load(params.config_files(CONFIG, scenario, controller))
        p.update(overrides)
        return p
    return _load
