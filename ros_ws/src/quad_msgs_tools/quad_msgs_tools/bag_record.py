"""
A recorded run as a :class:`~quad_bg_sim.analysis.run_record.RunRecord`.

Bags then go through the same metrics and plots as offline runs.

Topics read (relative names under an optional namespace; see quad_bg_sim/nodes/sim_node.py):
``joint_states`` (the samples: stamp = simulation time), ``joint_references`` and
``motor_currents`` (matched to the state they answer by stamp), ``odom`` (by stamp),
``foot_contacts`` and ``energy`` (labelled arrays whose last dimension names their state's
stamp, read by quad_gait.protocol; without one, the state logged just before them; with one
that does not parse as ``stamp=<sec>.<nanosec, 9 digits>``, none), and the transient-local
``sim_info`` / ``gait_info`` JSON strings (model, gait, parameters) when the bag has them. A
state published more than once (the simulator repeats its first state while it waits for the
gait node) counts once, its last copy. Messages are decoded with mcap_ros2 from the schema
stored in the bag (no rclpy).
"""

import bisect
import json
import math
from pathlib import Path
from typing import Any, Callable, Iterable

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import numpy as np

from quad_bg_sim.analysis.run_record import RunRecord
from quad_gait.protocol import parse_stamp_label, read_labelled, stamp_ns, yaw_of
from quad_msgs_tools.errors import BagError
from quad_msgs_tools.reader import BagReader

# The stamp of an array whose stamp label does not parse: it names no state (never matched).
_UNREADABLE = -1


class RunDataError(BagError):
    """A bag that lacks what a run record needs (one line, naming the bag and the topic)."""


def _stamp(label: str) -> int:
    try:
        return parse_stamp_label(label)
    except ValueError:
        return _UNREADABLE


def _labelled(msg: Any) -> tuple[list[str], list[float], int | None]:
    labels, data, stamp_text = read_labelled(msg)
    return list(labels), data.tolist(), None if stamp_text is None else _stamp(stamp_text)


def _decoders(reader: BagReader) -> dict[str, Any]:
    factory = DecoderFactory()
    out = {}
    for i, (name, (encoding, text)) in enumerate(reader.definitions().items()):
        decoder = factory.decoder_for('cdr', Schema(id=i + 1, name=name, encoding=encoding,
                                                    data=text.encode()))
        if decoder is not None:
            out[name] = decoder
    return out


def _topic(reader: BagReader, name: str, namespace: str) -> str | None:
    full = f"{namespace.rstrip('/')}/{name}" if namespace else f'/{name}'
    return full if full in reader.topics else None


def record_from_bag(path: str | Path, namespace: str = '',
                    warn: Callable[[str], None] | None = None) -> RunRecord:
    """
    Read a bag recorded from the node graph into a run record.

    :param warn: called with one line per topic whose arrays carry a stamp label that does not
        parse (those arrays are matched to no state).
    :raises RunDataError: the bag has no ``joint_states``, or they carry no joints.
    :raises BagError: the bag itself cannot be read.
    """
    reader = BagReader(path)
    topics = {n: _topic(reader, n, namespace) for n in (
        'joint_states', 'joint_references', 'motor_currents', 'odom', 'foot_contacts',
        'energy', 'sim_info', 'gait_info')}
    if topics['joint_states'] is None:
        raise RunDataError(f'{path}: no joint_states topic; not a recording of the simulator')
    decode = _decoders(reader)
    wanted = [t for t in topics.values() if t]
    by_topic: dict[str, list[tuple[int, Any]]] = {t: [] for t in wanted}
    for m in reader.messages(wanted):
        by_topic[m.topic].append((m.log_time, decode[m.type_name](m.data)))
    latest = {stamp_ns(msg.header.stamp): (log, msg)
              for log, msg in by_topic[topics['joint_states']]}
    states = [latest[stamp] for stamp in sorted(latest)]
    if not states or not states[0][1].name:
        raise RunDataError(f'{path}: joint_states has no messages with joint names')
    joints = tuple(states[0][1].name)
    info = _info(by_topic, topics)
    t = np.array([stamp_ns(s.header.stamp) for _, s in states], dtype=np.int64)
    n = len(states)
    index_of = {int(v): i for i, v in enumerate(t)}

    def by_stamp(topic: str | None, values) -> np.ndarray | None:
        if topic is None:
            return None
        out = np.full((n, len(joints)), np.nan)
        for _, msg in by_topic[topic]:
            stamp, row = values(msg)
            i = index_of.get(stamp)
            if i is not None and row is not None and len(row) == len(joints):
                out[i] = row
        return out

    theta = np.array([list(s.position) for _, s in states])
    omega = np.array([list(s.velocity) for _, s in states])
    reference = by_stamp(topics['joint_references'],
                         lambda m: (stamp_ns(m.header.stamp), list(m.position)))
    currents = by_stamp(topics['motor_currents'], _command_row)
    body = np.zeros((n, 6))
    if topics['odom']:
        for _, msg in by_topic[topics['odom']]:
            i = index_of.get(stamp_ns(msg.header.stamp))
            if i is not None:
                p, tw = msg.pose.pose, msg.twist.twist
                body[i] = [p.position.x, p.position.y, yaw_of(p.orientation), tw.linear.x,
                           tw.linear.y, tw.angular.z]
        body[:, 2] = np.unwrap(body[:, 2])
    sample_of = _StateIndex(index_of, [log for log, _ in states])
    if warn is not None:
        _warn_unreadable(path, by_topic, topics, warn)
    legs, stance, slip = _contacts(by_topic.get(topics['foot_contacts'] or '', []),
                                   sample_of, n)
    power_names, energies, stored, residual = _energies(
        by_topic.get(topics['energy'] or '', []), sample_of, n)
    meta: dict[str, Any] = {'source': str(path), 'bag': True}
    meta.update(info)
    return RunRecord(
        model=str(info.get('model', 'unknown')), gait=info.get('gait'), joints=joints,
        legs=legs, walking=bool(legs), power_names=power_names, t=(t - t[0]) / 1e9,
        theta=theta, omega=omega,
        reference=theta.copy() if reference is None else _fill(reference, theta),
        currents=np.zeros_like(theta) if currents is None else _fill(currents, 0 * theta),
        body=body, stance=stance, slip=slip, energies=energies, stored=stored,
        residual=residual, meta=meta)


def _warn_unreadable(path: str | Path, by_topic: dict[str, list],
                     topics: dict[str, str | None], warn: Callable[[str], None]) -> None:
    for name in ('motor_currents', 'foot_contacts', 'energy'):
        topic = topics[name]
        labels = [read_labelled(msg)[2] for _, msg in by_topic.get(topic, []) if topic]
        bad = [label for label in labels if label is not None and _stamp(label) == _UNREADABLE]
        if bad:
            warn(f'{path}: {topic}: {len(bad)} of {len(labels)} messages carry a stamp label '
                 f'that does not parse (first: {bad[0]!r}); they are matched to no state')


def _command_row(msg: Any) -> tuple[int | None, list[float]]:
    _, data, stamp = _labelled(msg)
    return stamp, data


def _fill(values: np.ndarray, default: np.ndarray) -> np.ndarray:
    # A sample with no matching message (the first state, before any answer) keeps the default.
    missing = np.isnan(values)
    values[missing] = default[missing]
    return values


class _StateIndex:
    """Which sample a labelled array belongs to: by its stamp label, else by log time."""

    def __init__(self, index_of: dict[int, int], state_log: list[int]) -> None:
        self.index_of, self.state_log = index_of, state_log

    def __call__(self, stamp: int | None, log_time: int) -> int | None:
        if stamp is not None:
            return self.index_of.get(stamp)
        return max(0, bisect.bisect_right(self.state_log, log_time) - 1)


def _contacts(messages: list[tuple[int, Any]], sample_of: _StateIndex, n: int):
    if not messages:
        return (), np.zeros((n, 0), dtype=bool), np.zeros((n, 0))
    labels, _, _ = _labelled(messages[0][1])
    legs = tuple(dict.fromkeys(label.split('/')[0] for label in labels))
    stance = np.zeros((n, len(legs)), dtype=bool)
    slip = np.zeros((n, len(legs)))
    for log, msg in messages:
        names, data, stamp = _labelled(msg)
        values = dict(zip(names, data))
        i = sample_of(stamp, log)
        if i is None:
            continue
        for k, leg in enumerate(legs):
            stance[i, k] = values.get(f'{leg}/stance', 0.0) > 0.5
            axes = [v for key, v in values.items() if key.startswith(f'{leg}/slip')]
            slip[i, k] = math.hypot(*axes) if axes else 0.0
    return legs, stance, slip


def _energies(messages: list[tuple[int, Any]], sample_of: _StateIndex, n: int):
    if not messages:
        return (), np.zeros((n, 0)), np.zeros(n), np.zeros(n)
    labels, _, _ = _labelled(messages[0][1])
    groups = tuple(k for k in labels if k not in ('stored_change', 'power_balance_residual'))
    energies = np.full((n, len(groups)), np.nan)
    stored = np.full(n, np.nan)
    residual = np.zeros(n)
    for log, msg in messages:
        names, data, stamp = _labelled(msg)
        values = dict(zip(names, data))
        i = sample_of(stamp, log)
        if i is None:
            continue
        energies[i] = [values.get(k, np.nan) for k in groups]
        stored[i] = values.get('stored_change', np.nan)
        residual[i] = values.get('power_balance_residual', 0.0)
    # Cumulative quantities: a sample without its message repeats the previous value.
    for column in (*energies.T, stored):
        _forward_fill(column)
    return groups, energies, stored, residual


def _forward_fill(column: np.ndarray) -> None:
    last = 0.0
    for i, v in enumerate(column):
        if np.isnan(v):
            column[i] = last
        else:
            last = v


def _info(by_topic: dict[str, list], topics: dict[str, str | None]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ('sim_info', 'gait_info'):
        topic = topics[key]
        for _, msg in by_topic.get(topic, []) if topic else []:
            try:
                doc = json.loads(msg.data)
            except ValueError:
                continue
            if isinstance(doc, dict):
                out.update(doc)
    return out


def records_from_bags(paths: Iterable[str | Path],
                      warn: Callable[[str], None] | None = None) -> dict[str, RunRecord]:
    """Read several bags, labelled by directory name (made unique); ``warn`` as for one."""
    out: dict[str, RunRecord] = {}
    for path in paths:
        label = Path(path).name or str(path)
        base, k = label, 2
        while label in out:
            label, k = f'{base}_{k}', k + 1
        out[label] = record_from_bag(path, warn=warn)
    return out
