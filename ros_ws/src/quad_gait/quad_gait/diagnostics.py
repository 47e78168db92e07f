"""
The gait node's health as diagnostic statuses (``/diagnostics``), judged once a wall second.

Pure (no rclpy): :func:`gait_statuses` turns two :class:`GaitSnapshot` values (now and the
previous one) into ``(level, name, message, key-values)`` tuples; the node turns them into
diagnostic_msgs/DiagnosticStatus. Two statuses: ``<node>: servo`` (WARN when answers hit the
current limit since the previous snapshot) and ``<node>: inputs`` (WARN when joint_states were
refused or cmd_vel was clamped or ignored since the previous snapshot).
"""

from dataclasses import dataclass, field
from typing import Mapping

OK, WARN, ERROR = 0, 1, 2
# Problems of the inputs (the kinds of the node's throttled warnings) that make inputs WARN.
INPUT_PROBLEMS = ('joints', 'length', 'finite', 'cmd_vel', 'clamped', 'timeout', 'no_info',
                  'sim_info')


@dataclass
class GaitSnapshot:
    """
    The gait node's counters at one instant.

    :param answered: joint_states answered.
    :param saturated: answers with a current at the servo's limit.
    :param current_limit: the servo's limit, A.
    :param problems: per kind of warning, how many times it happened (logged or not).
    """

    answered: int
    saturated: int
    current_limit: float
    problems: Mapping[str, int] = field(default_factory=dict)


def gait_statuses(prefix: str, now: GaitSnapshot, before: GaitSnapshot | None
                  ) -> list[tuple[int, str, str, tuple[tuple[str, str], ...]]]:
    """Return the statuses ``(level, name, message, key-values)`` of the gait node."""
    base = before or GaitSnapshot(0, 0, now.current_limit)
    saturated = now.saturated - base.saturated
    answered = now.answered - base.answered
    servo_values = (('answered', str(now.answered)), ('saturated answers', str(now.saturated)),
                    ('current limit A', f'{now.current_limit:g}'))
    if saturated > 0:
        servo = (WARN, f'{prefix}: servo', f'{saturated} of {answered} answers at the current '
                 f'limit {now.current_limit:g} A', servo_values)
    else:
        servo = (OK, f'{prefix}: servo', 'answering' if answered else 'no joint_states',
                 servo_values)
    recent = {k: n - base.problems.get(k, 0) for k, n in now.problems.items()
              if k in INPUT_PROBLEMS and n > base.problems.get(k, 0)}
    input_values = tuple((k, str(now.problems.get(k, 0))) for k in INPUT_PROBLEMS)
    if recent:
        inputs = (WARN, f'{prefix}: inputs', 'since the last: ' + ', '.join(
            f'{n} {k}' for k, n in sorted(recent.items())), input_values)
    else:
        inputs = (OK, f'{prefix}: inputs', 'no problem', input_values)
    return [servo, inputs]
