"""
TF frame names of a robot: the frame prefix, which keeps two robots' trees apart on ``/tf``.

Pure Python (no rclpy): the simulator node resolves its ``frame_prefix`` parameter with
:func:`resolve_frame_prefix`.
"""

import re

# What a prefix may hold: ROS name characters and '/' (tf2 refuses a leading '/').
_PREFIX = re.compile(r'[A-Za-z0-9_][A-Za-z0-9_/]*')
# The value of ``frame_prefix`` that derives the prefix from the node's namespace.
AUTO = 'auto'


def prefix_of_namespace(namespace: str) -> str:
    """
    Return the frame prefix a namespace implies: ``/robot1`` → ``robot1/``, ``/`` → ``''``.

    The convention of robot_state_publisher's ``frame_prefix`` in a namespaced launch.
    """
    ns = namespace.strip('/')
    return f'{ns}/' if ns else ''


def resolve_frame_prefix(value: str, namespace: str) -> str:
    """
    Return the frame prefix of a ``frame_prefix`` parameter value.

    :param value: ``auto`` (derive it from ``namespace``), ``''`` (none) or the prefix itself,
        prepended verbatim to every frame name (``robot1/`` gives ``robot1/base_link``).
    :param namespace: the node's namespace.
    :raises ValueError: one line naming the parameter: a leading '/', or a character that is
        not a letter, digit, '_' or '/'.
    """
    if value == AUTO:
        return prefix_of_namespace(namespace)
    if value and not _PREFIX.fullmatch(value):
        raise ValueError(f'parameter frame_prefix: {value!r} is not a frame prefix (letters, '
                         "digits, '_' and '/', not starting with '/'; e.g. 'robot1/'; "
                         f"'{AUTO}' derives it from the namespace, '' = none)")
    return value


# ``publish_tf`` values: every frame; odom → base_link only (robot_state_publisher draws the
# links from joint_states and robot_description); nothing.
PUBLISH_TF = ('all', 'odom', 'none')


def check_publish_tf(value: str) -> str:
    """
    Return a valid ``publish_tf`` value.

    :raises ValueError: one line naming the parameter and the valid values.
    """
    if value not in PUBLISH_TF:
        raise ValueError(f"parameter publish_tf: '{value}' is not one of "
                         f"{', '.join(PUBLISH_TF)} (all: odom, body and link frames; odom: "
                         'odom -> base_link only, for robot_state_publisher; none)')
    return value
