"""
Launch the simulator and a gait node (and the recorder), for a full ROS 2 install.

``ros2 launch quad_bg_sim walk.launch.py model:=quad gait:=trot real_time_factor:=1.0``;
``namespace:=robot1`` puts the nodes (and their topics and services) under ``/robot1``;
``record:=bags/run1`` also starts ``record -o bags/run1`` (quad_msgs_tools). The simulator's
exit, for any reason (``duration`` reached, an error, a signal), ends the whole launch: the
gait node and the recorder are stopped (SIGINT, so the recorder closes its bag), and the launch
exits. Nothing in the project depends on this file: ``bringup`` starts the same graph without
launch and applies the same rule (tests/test_launch_logic.py tests both). RViz
(config/rviz/quad.rviz) or Foxglove (config/foxglove/quad_layout.json) show the robot.
"""

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, GroupAction, LogInfo,
                            RegisterEventHandler)
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node, PushRosNamespace

# The launch arguments: name, default, description.
ARGUMENTS = (
    ('model', 'quad', 'leg, biped_single, biped, quad, quad3d or quad3d_held'),
    ('gait', 'trot', 'a gait of quad_gait config/gaits.yaml for the model'),
    ('real_time_factor', '1.0', '1.0 = wall clock, 0.0 = lockstep'),
    ('publish_rate', '500.0', 'state (and control) rate, Hz'),
    ('duration', '0.0', 'simulated seconds, then the simulator exits and the launch ends '
     '(0: run until stopped)'),
    ('namespace', '', 'ROS namespace of the nodes, e.g. robot1 (empty: the root)'),
    ('record', '', 'record a bag into this directory (must not exist; empty: no recording)'),
)


def generate_launch_description() -> LaunchDescription:
    """Return the graph: ``sim``, ``gait`` and optionally ``record``; the sim's exit ends it."""
    model = LaunchConfiguration('model')
    gait = LaunchConfiguration('gait')
    record = LaunchConfiguration('record')
    namespace = LaunchConfiguration('namespace')
    sim = Node(package='quad_bg_sim', executable='sim', name='sim', output='screen',
               parameters=[{'model': model, 'initial_gait': gait,
                            'real_time_factor': LaunchConfiguration('real_time_factor'),
                            'publish_rate': LaunchConfiguration('publish_rate'),
                            'duration': LaunchConfiguration('duration')}])
    gait_node = Node(package='quad_gait', executable='gait', name='gait', output='screen',
                     parameters=[{'model': model, 'gait': gait}])
    recorder = Node(package='quad_msgs_tools', executable='record', name='record',
                    output='screen', arguments=['-o', record],
                    condition=IfCondition(PythonExpression(["'", record, "' != ''"])))
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in ARGUMENTS),
        GroupAction([PushRosNamespace(namespace, condition=IfCondition(
            PythonExpression(["'", namespace, "' != ''"]))), sim, gait_node, recorder]),
        # The simulator's exit ends the launch: nothing keeps running a robot that is gone.
        RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=[
            LogInfo(msg='the simulator exited: shutting the launch down'),
            EmitEvent(event=Shutdown(reason='the simulator exited'))])),
    ])
