"""Start the pointing loop the demo starts: plant, position controller, wind, RF sensor, trajectory.

    ros2 launch antenna_pointing pointing.launch.py [params_file:=/path/to/dsn34m.yaml]

Each node is its own process. Defaults to the installed params/dsn34m.yaml (34-m antenna).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ('velocity_loop_plant', 'position_controller', 'wind_disturbance', 'rf_sensor',
         'trajectory_predict')


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('antenna_pointing'),
                                  'params', 'dsn34m.yaml')
    params_file = LaunchConfiguration('params_file')
    return LaunchDescription(
        [DeclareLaunchArgument('params_file', default_value=default_params,
                               description='ROS parameter file for all nodes')]
        + [Node(package='antenna_pointing', executable=name, name=name, output='screen',
                parameters=[params_file]) for name in NODES])
