"""
QoS profiles as rosbag2 stores them (metadata version 9), and its matching rules.

rosbag2 stores, per topic, the QoS profiles its publishers offered: in ``metadata.yaml`` as a
YAML list, in the MCAP channel metadata ``offered_qos_profiles`` as that list dumped to a YAML
string. Version 9 spells policies as rmw's strings (``keep_last``, ``reliable``,
``transient_local``, ...); versions up to 8 used rmw's enum integers, which are read too.
The integer values are rmw's (and rclpy's ``HistoryPolicy`` etc.), so the nodes convert an
rclpy profile with :func:`from_rmw_values` without this module importing rclpy.
"""

from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import yaml

# rmw's RMW_DURATION_INFINITE, as rosbag2 writes it.
INFINITE_NS = 9223372036854775807

HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
               4: 'best_available'}
DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
              4: 'best_available'}
LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
              5: 'best_available'}
# Foxy-era RMWs wrote their own "infinite" durations; rosbag2 reads them as infinite.
_FOXY_INFINITE = {(0x7FFFFFFFFFFFFFFF // 10**9, 0x7FFFFFFFFFFFFFFF % 10**9),
                  (0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)}


def _policy(table: dict[int, str], value: Any, what: str) -> str:
    if isinstance(value, bool):
        raise ValueError(f'QoS {what}: {value!r} is not a policy')
    if isinstance(value, int):
        if value not in table:
            raise ValueError(f'QoS {what}: unknown policy number {value}')
        return table[value]
    if isinstance(value, str) and value in table.values():
        return value
    raise ValueError(f'QoS {what}: unknown policy {value!r}')


def _duration_ns(value: Any, what: str) -> int:
    if not isinstance(value, dict) or 'sec' not in value or 'nsec' not in value:
        raise ValueError(f'QoS {what}: expected a mapping with sec and nsec, got {value!r}')
    sec, nsec = int(value['sec']), int(value['nsec'])
    if (sec, nsec) in _FOXY_INFINITE:
        return INFINITE_NS
    return min(sec * 10**9 + nsec, INFINITE_NS)


def _duration_dict(ns: int) -> dict[str, int]:
    return {'sec': ns // 10**9, 'nsec': ns % 10**9}


@dataclass(frozen=True)
class QosProfile:
    """
    One QoS profile in rosbag2's vocabulary; durations in nanoseconds.

    The defaults are rmw's default profile (reliable, volatile, keep last 10).
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'system_default'
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict[str, Any]:
        """
        Return the mapping rosbag2 (version 9) writes for this profile, in its key order.

        :return: the mapping.
        """
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration_dict(self.deadline_ns),
            'lifespan': _duration_dict(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration_dict(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, data: Any) -> 'QosProfile':
        """
        Read a profile mapping of any metadata version (policy strings or integers).

        :param data: the mapping.
        :return: the profile.
        :raises ValueError: a field is missing or has an unknown value.
        """
        if not isinstance(data, dict):
            raise ValueError(f'QoS profile: expected a mapping, got {data!r}')
        try:
            return cls(
                history=_policy(HISTORY, data['history'], 'history'),
                depth=int(data['depth']),
                reliability=_policy(RELIABILITY, data['reliability'], 'reliability'),
                durability=_policy(DURABILITY, data['durability'], 'durability'),
                deadline_ns=_duration_ns(data['deadline'], 'deadline'),
                lifespan_ns=_duration_ns(data['lifespan'], 'lifespan'),
                liveliness=_policy(LIVELINESS, data['liveliness'], 'liveliness'),
                liveliness_lease_duration_ns=_duration_ns(
                    data['liveliness_lease_duration'], 'liveliness_lease_duration'),
                avoid_ros_namespace_conventions=bool(data['avoid_ros_namespace_conventions']),
            )
        except KeyError as exc:
            raise ValueError(f'QoS profile: missing field {exc.args[0]}') from None
        except (TypeError, ValueError) as exc:
            raise ValueError(str(exc)) from None


def from_rmw_values(history: int, depth: int, reliability: int, durability: int,
                    deadline_ns: int, lifespan_ns: int, liveliness: int,
                    liveliness_lease_duration_ns: int,
                    avoid_ros_namespace_conventions: bool) -> QosProfile:
    """
    Build a profile from rmw's integer policies, as rclpy's QoSProfile holds them.

    :return: the profile.
    :raises ValueError: an integer is not an rmw policy.
    """
    return QosProfile(
        history=_policy(HISTORY, int(history), 'history'), depth=int(depth),
        reliability=_policy(RELIABILITY, int(reliability), 'reliability'),
        durability=_policy(DURABILITY, int(durability), 'durability'),
        deadline_ns=min(int(deadline_ns), INFINITE_NS),
        lifespan_ns=min(int(lifespan_ns), INFINITE_NS),
        liveliness=_policy(LIVELINESS, int(liveliness), 'liveliness'),
        liveliness_lease_duration_ns=min(int(liveliness_lease_duration_ns), INFINITE_NS),
        avoid_ros_namespace_conventions=bool(avoid_ros_namespace_conventions))


def rmw_value(table: dict[int, str], name: str) -> int:
    """
    Return rmw's integer for a policy name.

    :param table: one of HISTORY, RELIABILITY, DURABILITY, LIVELINESS.
    :param name: the policy name.
    :return: the integer.
    """
    return next(k for k, v in table.items() if v == name)


def dump_profiles(profiles: Iterable[QosProfile]) -> str:
    """
    Serialize profiles the way rosbag2 fills the ``offered_qos_profiles`` channel metadata.

    :param profiles: the offered profiles.
    :return: a YAML list (``''`` for none, as rosbag2 reads an empty string as no profiles).
    """
    items = [p.to_dict() for p in profiles]
    if not items:
        return ''
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False)


def load_profiles(data: str | Sequence[Any] | None) -> tuple[QosProfile, ...]:
    """
    Read offered profiles from a YAML string (channel metadata) or a parsed YAML list.

    :param data: the string or list; empty or None means no profiles.
    :return: the profiles.
    :raises ValueError: not a list of valid profiles.
    """
    if not data:
        return ()
    if isinstance(data, str):
        try:
            data = yaml.safe_load(data)
        except yaml.YAMLError:
            raise ValueError('offered_qos_profiles is not valid YAML') from None
        if not data:
            return ()
    if not isinstance(data, list):
        raise ValueError(f'offered_qos_profiles: expected a list, got {type(data).__name__}')
    return tuple(QosProfile.from_dict(item) for item in data)


def request_for_offers(offers: Sequence[QosProfile], depth: int,
                       history: str = 'keep_last') -> QosProfile:
    """
    Choose the subscription profile that receives from every publisher (rosbag2's rule).

    Reliable only if every publisher is reliable, transient local only if every publisher is
    (so latched messages such as ``robot_description`` are received); otherwise best effort
    or volatile, which match everyone.

    :param offers: the publishers' offered profiles.
    :param depth: the history depth to request (keep last).
    :param history: ``keep_last``, or ``keep_all``: a reliable reader that never overwrites
        a sample it has not taken (full, it stops acknowledging, and the publisher's history
        then bounds how far it may fall behind).
    :return: the profile to subscribe with.
    """
    if not offers:
        return QosProfile(history=history, depth=depth)
    reliable = all(o.reliability == 'reliable' for o in offers)
    latched = all(o.durability == 'transient_local' for o in offers)
    return QosProfile(history=history, depth=depth,
                      reliability='reliable' if reliable else 'best_effort',
                      durability='transient_local' if latched else 'volatile')


def offer_for_playback(recorded: Sequence[QosProfile], default_depth: int = 10) -> QosProfile:
    """
    Choose the publisher profile for replaying a topic (rosbag2's rule).

    If every recorded publisher offered the same compatibility-relevant policies, offer those;
    otherwise rmw's default profile. DDS does not report a publisher's history, so an
    unknown history becomes keep last ``default_depth`` (at least 1).

    :param recorded: the profiles stored for the topic.
    :param default_depth: depth used when the recorded history is not usable.
    :return: the profile to publish with.
    """
    if not recorded:
        return QosProfile(depth=default_depth)
    first = recorded[0]

    def key(p: QosProfile) -> tuple:
        return (p.reliability, p.durability, p.deadline_ns, p.liveliness,
                p.liveliness_lease_duration_ns)

    if any(key(p) != key(first) for p in recorded[1:]):
        return QosProfile(depth=default_depth)
    if first.history == 'keep_last' and first.depth > 0:
        history, depth = 'keep_last', first.depth
    elif first.history == 'keep_all':
        history, depth = 'keep_all', 0
    else:
        history, depth = 'keep_last', max(default_depth, 1)
    reliability = first.reliability if first.reliability in ('reliable', 'best_effort') \
        else 'reliable'
    durability = first.durability if first.durability in ('volatile', 'transient_local') \
        else 'volatile'
    liveliness = first.liveliness if first.liveliness in ('automatic', 'manual_by_topic') \
        else 'system_default'
    return QosProfile(history=history, depth=depth, reliability=reliability,
                      durability=durability, deadline_ns=first.deadline_ns,
                      lifespan_ns=first.lifespan_ns, liveliness=liveliness,
                      liveliness_lease_duration_ns=first.liveliness_lease_duration_ns,
                      avoid_ros_namespace_conventions=first.avoid_ros_namespace_conventions)
