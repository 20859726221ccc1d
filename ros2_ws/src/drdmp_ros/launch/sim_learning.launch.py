"""ros2 launch drdmp_ros sim_learning.launch.py [config:=STACK.yaml]

Starts the nodes of a stack description (default: the installed config/stack.yaml, the
simulated two-WAM learning stack; config/stack_real.yaml for the real robots) with the same
parameters, remappings, respawn and required-node rules as ``drdmp stack``: both read the file
with drdmp_ros._stack.load_stack, so they cannot drift apart.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from drdmp_ros._stack import load_stack


def _nodes(context):
    stack = load_stack(LaunchConfiguration("config").perform(context))
    actions = []
    for spec in stack.nodes:
        parameters = [str(stack.params_file)] if stack.params_file else []
        if spec.parameters:
            parameters.append(dict(spec.parameters))
        actions.append(Node(
            package="drdmp_ros", executable=spec.executable, name=spec.name,
            parameters=parameters, remappings=list(spec.remappings.items()),
            respawn=spec.respawn, respawn_delay=1.0,
            on_exit=[Shutdown(reason=f"{spec.name} exited")] if spec.required else None,
            output="screen"))
    return actions


def generate_launch_description():
    default = os.path.join(get_package_share_directory("drdmp_ros"), "config", "stack.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value=default,
                              description="stack description (config/stack.yaml format)"),
        OpaqueFunction(function=_nodes),
    ])
