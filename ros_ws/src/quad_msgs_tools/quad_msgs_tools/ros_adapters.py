"""The conversions between rclpy objects and the core's plain data (the nodes use them)."""

import importlib

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)

from quad_msgs_tools import qos
from quad_msgs_tools.errors import UnknownMessageTypeError
from quad_msgs_tools.msgdefs import split_type_name


def message_class(type_name: str) -> type:
    """
    Import the Python class of a message type.

    :param type_name: ``pkg/msg/Type``.
    :return: the class.
    :raises UnknownMessageTypeError: the name is malformed or the package is not installed.
    """
    package, folder, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f'{package}.{folder}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise UnknownMessageTypeError(
            f"message type '{type_name}' is not installed (no Python module {package}.{folder}"
            f' with {name})') from None


def from_rclpy(profile: QoSProfile) -> qos.QosProfile:
    """
    Convert an rclpy profile (e.g. from a publisher's endpoint info).

    :param profile: the rclpy profile.
    :return: the core profile.
    """
    return qos.from_rmw_values(
        int(profile.history), profile.depth, int(profile.reliability), int(profile.durability),
        profile.deadline.nanoseconds, profile.lifespan.nanoseconds, int(profile.liveliness),
        profile.liveliness_lease_duration.nanoseconds, profile.avoid_ros_namespace_conventions)


def to_rclpy(profile: qos.QosProfile) -> QoSProfile:
    """
    Convert a core profile for creating a publisher or subscription.

    :param profile: the core profile.
    :return: the rclpy profile.
    """
    def duration(ns: int) -> Duration:
        return Duration(nanoseconds=ns)

    return QoSProfile(
        history=HistoryPolicy(qos.rmw_value(qos.HISTORY, profile.history)),
        depth=max(profile.depth, 1),
        reliability=ReliabilityPolicy(qos.rmw_value(qos.RELIABILITY, profile.reliability)),
        durability=DurabilityPolicy(qos.rmw_value(qos.DURABILITY, profile.durability)),
        deadline=duration(profile.deadline_ns), lifespan=duration(profile.lifespan_ns),
        liveliness=LivelinessPolicy(qos.rmw_value(qos.LIVELINESS, profile.liveliness)),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration_ns),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)
