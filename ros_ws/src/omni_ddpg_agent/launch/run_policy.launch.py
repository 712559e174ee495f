"""ros2 launch omni_ddpg_agent run_policy.launch.py [name:=value ...]

The 'run_policy' set-up of omni_ddpg_agent.setups (the same description omni-launch runs in
one process): its arguments and defaults are listed there.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from omni_ddpg_agent.setups import ARGUMENTS, nodes

SETUP = 'run_policy'


def _nodes(context):
    args = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS[SETUP]}
    return [Node(package=s.package, executable=s.executable, parameters=[s.parameters],
                 output='screen') for s in nodes(SETUP, args)]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(k, default_value=v) for k, v in ARGUMENTS[SETUP].items()]
        + [OpaqueFunction(function=_nodes)])
