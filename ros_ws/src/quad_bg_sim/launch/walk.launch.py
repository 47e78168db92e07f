"""
Launch the simulator and a gait node, for users with a full ROS 2 install (ros2 launch).

``ros2 launch quad_bg_sim walk.launch.py model:=quad gait:=trot real_time_factor:=1.0``.
Nothing in the project depends on this file: ``bringup`` starts the same graph without launch
(and without rclpy in its own process). RViz or Foxglove show the robot from ``robot_markers``
in the ``odom`` frame.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Return the graph: ``sim`` and ``gait`` with the model, gait and pace given."""
    model = LaunchConfiguration('model')
    gait = LaunchConfiguration('gait')
    rtf = LaunchConfiguration('real_time_factor')
    rate = LaunchConfiguration('publish_rate')
    return LaunchDescription([
        DeclareLaunchArgument('model', default_value='quad',
                              description='leg, biped_single, biped, quad, quad3d or quad3d_held'),
        DeclareLaunchArgument('gait', default_value='trot',
                              description='a gait of quad_gait config/gaits.yaml for the model'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='1.0 = wall clock, 0.0 = lockstep'),
        DeclareLaunchArgument('publish_rate', default_value='500.0',
                              description='state (and control) rate, Hz'),
        Node(package='quad_bg_sim', executable='sim', name='sim', output='screen',
             parameters=[{'model': model, 'initial_gait': gait, 'real_time_factor': rtf,
                          'publish_rate': rate}]),
        Node(package='quad_gait', executable='gait', name='gait', output='screen',
             parameters=[{'model': model, 'gait': gait}]),
    ])
