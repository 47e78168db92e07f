"""QoS profiles in rosbag2's two spellings, and the record/replay matching rules."""

import pytest
import yaml

from quad_msgs_tools.qos import (
    dump_profiles, from_rmw_values, INFINITE_NS, load_profiles, offer_for_playback,
    QosProfile, request_for_offers)


V9 = """- history: keep_last
  depth: 10
  reliability: reliable
  durability: transient_local
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false
"""


def test_version_9_text_round_trips_exactly():
    [p] = load_profiles(V9)
    assert p == QosProfile(durability='transient_local', liveliness='automatic')
    assert dump_profiles([p]) == V9


def test_version_8_integers_and_foxy_infinities():
    data = yaml.safe_load(V9)
    data[0].update(history=1, reliability=2, durability=2, liveliness=1,
                   deadline={'sec': 2147483647, 'nsec': 4294967295},
                   lifespan={'sec': 1, 'nsec': 5})
    [p] = load_profiles(data)
    assert (p.history, p.reliability, p.durability, p.liveliness) == (
        'keep_last', 'best_effort', 'volatile', 'automatic')
    assert p.deadline_ns == INFINITE_NS and p.lifespan_ns == 1_000_000_005


@pytest.mark.parametrize('change, message', [
    ({'reliability': 'sometimes'}, "unknown policy 'sometimes'"),
    ({'durability': 9}, 'unknown policy number 9'),
    ({'deadline': 5}, 'expected a mapping with sec and nsec'),
    ({'history': True}, 'is not a policy'),
])
def test_bad_profiles(change, message):
    data = yaml.safe_load(V9)
    data[0].update(change)
    with pytest.raises(ValueError, match=message):
        load_profiles(data)
    with pytest.raises(ValueError, match='missing field depth'):
        load_profiles([{k: v for k, v in yaml.safe_load(V9)[0].items() if k != 'depth'}])
    with pytest.raises(ValueError, match='expected a list'):
        load_profiles('a: 1')


def test_empty_means_no_profiles():
    assert load_profiles('') == load_profiles(None) == load_profiles([]) == ()
    assert dump_profiles([]) == ''


def test_rmw_integers_as_rclpy_reports_an_endpoint():
    # Fast DDS reports history UNKNOWN (3) with depth 0 for a remote publisher.
    p = from_rmw_values(3, 0, 1, 1, INFINITE_NS, INFINITE_NS, 1, INFINITE_NS, False)
    assert (p.history, p.depth, p.reliability, p.durability) == (
        'unknown', 0, 'reliable', 'transient_local')


def test_request_matches_every_publisher():
    reliable_latched = QosProfile(durability='transient_local')
    best_effort = QosProfile(reliability='best_effort')
    r = request_for_offers([reliable_latched, reliable_latched], 500)
    assert (r.reliability, r.durability, r.depth) == ('reliable', 'transient_local', 500)
    r = request_for_offers([reliable_latched, best_effort], 500)
    assert (r.reliability, r.durability) == ('best_effort', 'volatile')
    assert request_for_offers([], 7) == QosProfile(depth=7)


def test_playback_offer():
    latched = QosProfile(history='unknown', depth=0, durability='transient_local')
    p = offer_for_playback([latched, latched], 100)
    assert (p.history, p.depth, p.durability) == ('keep_last', 100, 'transient_local')
    mixed = offer_for_playback([latched, QosProfile(reliability='best_effort')], 100)
    assert mixed == QosProfile(depth=100)
    assert offer_for_playback([QosProfile(history='keep_all', depth=0)]).history == 'keep_all'
    assert offer_for_playback([QosProfile(depth=3)]).depth == 3
