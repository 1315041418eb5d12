"""The edge_servo cell: the simulated robot and camera and the three servo nodes.

    ros2 launch edge_servo edge_servo.launch.py
    ros2 launch edge_servo edge_servo.launch.py sim:=false            # a real robot and camera
    ros2 launch edge_servo edge_servo.launch.py params_file:=/abs/path/rsi_4ms.yaml

Every node gets the package's parameter files from share/edge_servo/params (the cell and the
joint limits for every node, then the node's own file), then `params_file` when given, then
use_sim_time. The nodes read the same package files by themselves when started without a launch
file, so `ros2 run edge_servo <node>` behaves the same.

Arguments:
  sim           true: start sim_joint_state and sim_camera too (default true)
  params_file   one more parameter file for every node, after the package's (default none)
  use_sim_time  follow /clock (default false)
  log_level     debug, info, warn, error or fatal (default info)

A value outside these gets launch's own error, naming the valid ones; a params_file that is not a
file stops the launch before any node starts.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = 'edge_servo'
# The robot and camera stand-ins, started only with sim:=true.
SIM_NODES = ['sim_joint_state', 'sim_camera']
SERVO_NODES = ['edge_extractor', 'impedance_trajectory', 'joint_feedforward']


# launch checks each value against these and names the valid ones when it is not.
BOOLEANS = ['true', 'false', 'True', 'False', '1', '0']
LOG_LEVELS = ['debug', 'info', 'warn', 'error', 'fatal', 'DEBUG', 'INFO', 'WARN', 'ERROR', 'FATAL']


def _true(text):
    return text.strip().lower() in ('true', '1')


def node_parameter_files(share, node):
    """The package's parameter files of `node`, in the order the node itself reads them."""
    params = os.path.join(share, 'params')
    files = [
        os.path.join(params, 'kr6r900sixx_limits.yaml'),
        os.path.join(params, 'cell.yaml'),
    ]
    own = os.path.join(params, f'{node}.yaml')
    if os.path.isfile(own):
        files.append(own)
    return files


def _nodes(context):
    share = get_package_share_directory(PACKAGE)
    sim = _true(LaunchConfiguration('sim').perform(context))
    extra = LaunchConfiguration('params_file').perform(context).strip()
    use_sim_time = _true(LaunchConfiguration('use_sim_time').perform(context))
    log_level = LaunchConfiguration('log_level').perform(context)
    if extra and not os.path.isfile(extra):
        raise FileNotFoundError(f"params_file '{extra}' is not a file")
    nodes = []
    for name in (SIM_NODES if sim else []) + SERVO_NODES:
        parameters = node_parameter_files(share, name)
        if extra:
            parameters.append(extra)
        parameters.append({'use_sim_time': use_sim_time})
        nodes.append(Node(
            package=PACKAGE,
            executable=name,
            name=name,
            output='screen',
            parameters=parameters,
            ros_arguments=['--log-level', log_level],
        ))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('sim', default_value='true', choices=BOOLEANS,
                              description='start the simulated robot and camera'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='one more parameter file for every node'),
        DeclareLaunchArgument('use_sim_time', default_value='false', choices=BOOLEANS,
                              description='follow /clock'),
        DeclareLaunchArgument('log_level', default_value='info', choices=LOG_LEVELS,
                              description='the nodes\' log level'),
        OpaqueFunction(function=_nodes),
    ])
