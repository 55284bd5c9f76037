"""Start the six nodes the demo starts: plant, controller, wind, RF sensor, TLC, trajectory,
with the params file and this file's arguments, which replace the same keys of the params file
(`lockstep`, `realtime_priority` / `nice`, tlc_lookup's `table_file`, and each node's
`lockstep_wait_for`); the demo's own overrides are in README "With a ROS 2 Jazzy install".

    ros2 launch antenna_pointing pointing.launch.py [params_file:=/path/to/dsn34m.yaml]
        [lockstep:=true] [tlc_table:=/path/to/table.csv]
        [realtime_priority:=50] [aux_nice:=5]

Each node is its own process. Defaults to the installed params/dsn34m.yaml (34-m antenna).
`lockstep:=true` runs the loop in lock-step sim time (the plant publishes /clock and advances a
tick once the controller, which awaits the trajectory, rf_sensor, tlc_lookup and wind node of
that tick, and the wind node have answered; see README "Lock-step simulation"). `tlc_table` is a table
built with `antenna-pointing tlc build` (empty: no correction). `realtime_priority` (SCHED_FIFO,
needs CAP_SYS_NICE or an rtprio limit) is given to the servo pair, plant and controller, and
`aux_nice` to the four other nodes, as `make bench` runs them (README "Real time").
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

NODES = ('velocity_loop_plant', 'position_controller', 'wind_disturbance', 'rf_sensor',
         'tlc_lookup', 'trajectory_predict')
#: What each node awaits per tick in lock-step (read-only parameters, unused otherwise).
LOCKSTEP_WAIT_FOR = {'velocity_loop_plant': 'velocity_command,wind_disturbance',
                     'position_controller': 'pointing_command,rf_sensor,tlc_lookup,'
                                            'wind_disturbance',
                     'rf_sensor': 'pointing_command,tlc_lookup'}
SERVO_PAIR = ('velocity_loop_plant', 'position_controller')


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('antenna_pointing'),
                                  'params', 'dsn34m.yaml')
    params_file = LaunchConfiguration('params_file')

    def arg(name, value_type):
        # typed, not by YAML rules: by those a table file named '1' or 'on' would reach the
        # node as an integer or a bool, and the node would refuse it
        return ParameterValue(LaunchConfiguration(name), value_type=value_type)

    def overrides(name):
        p = {'lockstep': arg('lockstep', bool)}
        if name in SERVO_PAIR:
            p['realtime_priority'] = arg('realtime_priority', int)
        else:
            p['nice'] = arg('aux_nice', int)
        if name in LOCKSTEP_WAIT_FOR:
            p['lockstep_wait_for'] = LOCKSTEP_WAIT_FOR[name]
        if name == 'tlc_lookup':
            p['table_file'] = arg('tlc_table', str)
        return p
    return LaunchDescription(
        [DeclareLaunchArgument('params_file', default_value=default_params,
                               description='ROS parameter file for all nodes'),
         DeclareLaunchArgument('lockstep', default_value='false',
                               description='lock-step sim time (deterministic, faster than '
                                           'real time)'),
         DeclareLaunchArgument('tlc_table', default_value='',
                               description='TLC table CSV for tlc_lookup (empty: none)'),
         DeclareLaunchArgument('realtime_priority', default_value='0',
                               description='SCHED_FIFO priority of plant and controller '
                                           '(0: normal scheduling)'),
         DeclareLaunchArgument('aux_nice', default_value='0',
                               description='nice value of the four auxiliary nodes')]
        + [Node(package='antenna_pointing', executable=name, name=name, output='screen',
                parameters=[params_file, overrides(name)]) for name in NODES])
