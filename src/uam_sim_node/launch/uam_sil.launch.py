"""The four-node UAM SIL graph for a full ROS 2 Jazzy install (ros2 launch).

    ros2 launch uam_sim_node uam_sil.launch.py scenario:=nominal controller:=stwca \
        [config_dir:=/path/to/config] [lockstep:=true] [duration:=5.0] [composed:=true]

Starts sim_node, clik_node, quad_controller and arm_controller with the same --params-file
list as `uam batch` / `uam run` (uam_core.params.config_files: uam.yaml, mission.yaml,
controllers/<controller>.yaml, scenarios/<scenario>.yaml): composed in one uam_container
process (the default, as `uam run`), or with composed:=false one process per node. The
sim node's own settings go in a section named after it (in a container a plain dict would
reach every node). The whole launch shuts down when the process hosting the sim node exits
(the scenario ended or a node failed; its exit code tells which). Keep the DDS isolation
of docs/design.md section 4: export
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of the run's own before
launching (`uam run` does it for you where ros2 launch is not installed).
"""

import os
import tempfile
from pathlib import Path

import yaml

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _default_config_dir() -> str:
    """Return $UAM_CONFIG_DIR, else the repository's config/.

    This file is symlinked from src/ by colcon --symlink-install, so its real path leads
    back to the repository.
    """
    env = os.environ.get('UAM_CONFIG_DIR')
    if env:
        return env
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'config' / 'uam.yaml').is_file():
            return str(parent / 'config')
    return str(Path.cwd() / 'config')


def _nodes(context, *args, **kwargs):
    from uam_core.params import config_files

    config_dir = LaunchConfiguration('config_dir').perform(context)
    scenario = LaunchConfiguration('scenario').perform(context)
    controller = LaunchConfiguration('controller').perform(context)
    lockstep = LaunchConfiguration('lockstep').perform(context).strip().lower() == 'true'
    duration = LaunchConfiguration('duration').perform(context).strip()
    composed = LaunchConfiguration('composed').perform(context).strip().lower() == 'true'
    files = [str(f) for f in config_files(config_dir, scenario, controller)]
    sim_overrides = {'lockstep': lockstep}
    if duration:
        sim_overrides['scenario.duration'] = float(duration)
    settings = tempfile.NamedTemporaryFile('w', prefix='uam-launch-', suffix='.yaml',
                                           delete=False)
    with settings:
        yaml.safe_dump({'sim_node': {'ros__parameters': sim_overrides}}, settings)
    if composed:
        # No name=: it would rename every node of the process.
        container = Node(package='uam_runtime', executable='uam_container', output='screen',
                         arguments=['--nodes',
                                    'sim_node,clik_node,quad_controller,arm_controller'],
                         parameters=files + [settings.name])
        stop = RegisterEventHandler(OnProcessExit(
            target_action=container,
            on_exit=[EmitEvent(event=Shutdown(reason='uam_container finished'))]))
        return [container, stop]
    sim = Node(package='uam_sim_node', executable='sim_node', name='sim_node', output='screen',
               parameters=files + [settings.name])
    nodes = [
        sim,
        Node(package='uam_clik_node', executable='clik_node', name='clik_node',
             output='screen', parameters=files),
        Node(package='uam_control_node', executable='quad_controller', name='quad_controller',
             output='screen', parameters=files),
        Node(package='uam_control_node', executable='arm_controller', name='arm_controller',
             output='screen', parameters=files),
    ]
    stop = RegisterEventHandler(OnProcessExit(
        target_action=sim, on_exit=[EmitEvent(event=Shutdown(reason='sim_node finished'))]))
    return nodes + [stop]


def generate_launch_description():
    """Return the launch description of the graph (ros2 launch's entry point)."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='nominal',
                              description='config/scenarios/<scenario>.yaml'),
        DeclareLaunchArgument('controller', default_value='stwca',
                              description='config/controllers/<controller>.yaml'),
        DeclareLaunchArgument('config_dir', default_value=_default_config_dir(),
                              description='folder holding uam.yaml, mission.yaml, ...'),
        DeclareLaunchArgument('lockstep', default_value='true',
                              description='true: deterministic lockstep; false: real time'),
        DeclareLaunchArgument('duration', default_value='',
                              description='simulated seconds (empty: scenario.duration)'),
        DeclareLaunchArgument('composed', default_value='true',
                              description='true: the four nodes in one uam_container; '
                                          'false: one process per node'),
        OpaqueFunction(function=_nodes),
    ])
