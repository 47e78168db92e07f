"""The replay schedule: deadlines scale with the rate, ticks interleave, offsets skip."""

import pytest

from quad_msgs_tools.errors import BagError
from quad_msgs_tools.playback import loop_passes, PlaybackOptions, schedule
from quad_msgs_tools.reader import BagMessage


S = 10**9


def msgs(*times):
    return [BagMessage('/t', 'std_msgs/msg/String', t, t, b'') for t in times]


def test_messages_only_at_rate_one_and_two():
    bag = msgs(5 * S, 5 * S + S // 2, 7 * S)
    events = list(schedule(bag, 5 * S, PlaybackOptions(clock_rate_hz=0)))
    assert [e.wall_offset_s for e in events] == [0.0, 0.5, 2.0]
    assert [e.message for e in events] == bag
    fast = list(schedule(bag, 5 * S, PlaybackOptions(rate=2.0, clock_rate_hz=0)))
    assert [e.wall_offset_s for e in fast] == [0.0, 0.25, 1.0]


def test_clock_ticks_every_wall_period_and_stop_with_the_last_message():
    bag = msgs(0, S)
    events = list(schedule(bag, 0, PlaybackOptions(rate=0.5, clock_rate_hz=4)))
    ticks = [e for e in events if e.message is None]
    # 4 ticks per wall second at half speed: one every 0.125 s of recorded time.
    assert [t.bag_time_ns for t in ticks] == [k * S // 8 for k in range(9)]
    assert [t.wall_offset_s for t in ticks] == pytest.approx([k * 0.25 for k in range(9)])
    assert events[0].message is None and events[1].message is bag[0]   # tick first on a tie
    assert events[-1].message is bag[1]


def test_start_offset_skips_and_rebases():
    bag = msgs(0, S, 2 * S, 3 * S)
    events = list(schedule(bag, 0, PlaybackOptions(start_offset_s=1.5, clock_rate_hz=0)))
    assert [(e.bag_time_ns, e.wall_offset_s) for e in events] == [(2 * S, 0.5), (3 * S, 1.5)]


def test_loop_passes():
    passes = loop_passes(lambda: msgs(0, S), 0, PlaybackOptions(clock_rate_hz=0, loop=True))
    first, second = next(passes), next(passes)
    assert [e.wall_offset_s for e in first] == [e.wall_offset_s for e in second] == [0.0, 1.0]
    once = list(loop_passes(lambda: msgs(0), 0, PlaybackOptions(clock_rate_hz=0)))
    assert len(once) == 1


@pytest.mark.parametrize('options, message', [
    (PlaybackOptions(rate=0), '--rate must be positive'),
    (PlaybackOptions(rate=float('nan')), '--rate must be positive'),
    (PlaybackOptions(start_offset_s=-1), '--start-offset must not be negative'),
    (PlaybackOptions(clock_rate_hz=-5), '--clock-rate must not be negative'),
])
def test_bad_options(options, message):
    with pytest.raises(BagError, match=message):
        options.check()


# -- one clock and --remap ------------------------------------------------------------------
def test_plan_plays_the_recorded_clock_when_the_bag_has_one():
    from quad_msgs_tools.playback import plan_topics
    plan = plan_topics(['/clock', '/odom'], None, 'auto', 100.0, {})
    assert (plan.clock, plan.topics) == ('recorded', ['/clock', '/odom'])
    # --topics without /clock: the player's own clock instead.
    plan = plan_topics(['/clock', '/odom'], ['/odom'], 'auto', 100.0, {})
    assert (plan.clock, plan.topics) == ('own', ['/odom'])


def test_plan_never_publishes_two_clocks():
    from quad_msgs_tools.playback import plan_topics
    assert plan_topics(['/clock', '/odom'], None, 'own', 50.0, {}).topics == ['/odom']
    assert plan_topics(['/clock', '/odom'], None, 'none', 50.0, {}).topics == ['/odom']
    assert plan_topics(['/odom'], None, 'auto', 0.0, {}).clock == 'none'
    plan = plan_topics(['/odom'], None, 'auto', 10.0,
                       {'/clock': '/replay/clock'})
    assert (plan.clock, plan.clock_name, plan.names) == ('own', '/replay/clock',
                                                         {'/odom': '/odom'})


def test_remaps_parse_and_name_the_bad_rule():
    from quad_msgs_tools.playback import parse_remaps
    assert parse_remaps(['odom:=r1/odom', '/a:=/b']) == {'/odom': '/r1/odom', '/a': '/b'}
    for bad in ('odom', ':=x', 'a:=', 'a:=b c', 'a/:=b', 'a:=//b'):
        with pytest.raises(BagError, match='expected FROM:=TO'):
            parse_remaps([bad])
