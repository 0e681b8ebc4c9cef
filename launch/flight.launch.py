"""The whole rollsf_ros graph as separate processes: `ros2 launch rollsf_ros flight.launch.py`.

The node list, namespaces and parameters come from `rollsf_ros.graph`, the same description
`rollsf run` instantiates in one process, so the two cannot drift apart.

Arguments:
    config: ROS 2 parameters file (default: the package's config/flight.yaml).
    out: bag folder for the recorder (default: bags/<UTC time>).
    set: space-separated NODE.PARAM=VALUE overrides, as `rollsf run --set` (NODE
        `/<lane>/sf_corrector` sets one lane).
"""

from __future__ import annotations

import time
from pathlib import Path

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from rollsf_ros.graph import PACKAGE, flight_nodes
from rollsf_ros.run_config import default_config_path, load_config


def _nodes(context, *_args, **_kwargs):
    config_file = LaunchConfiguration('config').perform(context)
    sets = LaunchConfiguration('set').perform(context).split()
    out = LaunchConfiguration('out').perform(context)
    config = load_config(Path(config_file) if config_file else None, sets)
    out_dir = Path(out or f'bags/{time.strftime("%Y%m%d_%H%M%S", time.gmtime())}')
    return [
        Node(package=PACKAGE, executable=spec.executable, name=spec.name,
             namespace=spec.namespace, parameters=[spec.parameters],
             remappings=list(spec.remappings), output='screen')
        for spec in flight_nodes(config, out_dir)
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value=str(default_config_path())),
        DeclareLaunchArgument('out', default_value=''),
        DeclareLaunchArgument('set', default_value=''),
        OpaqueFunction(function=_nodes),
    ])
