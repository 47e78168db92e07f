"""
Velocity-command profiles: ``segments:``, a list of ``{t: s, vx: m/s, wz: rad/s}``, in YAML.

Each segment holds from its start time ``t`` until the next one starts; before the first, the
robot walks the open-loop schedule. ``simulate --cmd-vel PROFILE.yaml`` drives the offline run
with one (config/cmd_vel_*.yaml are examples).
"""

from dataclasses import dataclass
import pathlib
from typing import Sequence

from quad_gait.config import as_float, check_keys, data_error, load_yaml


@dataclass(frozen=True)
class Segment:
    """From clock time ``t`` [s] on: forward speed ``vx`` [m/s] and yaw rate ``wz`` [rad/s]."""

    t: float
    vx: float = 0.0
    wz: float = 0.0


def parse_profile(data: object, path: str | pathlib.Path) -> tuple[Segment, ...]:
    """
    Check a profile's data: a non-empty list of segments whose times increase.

    :param data: the YAML document: a mapping with the one key ``segments``.
    :param path: the file, for the messages.
    :raises ValueError: naming the file and the segment's key.
    """
    data = check_keys(data, path, '', ('segments',))['segments']
    if not isinstance(data, list) or not data:
        raise data_error(path, 'segments', 'expected a non-empty list of {t, vx, wz}')
    out: list[Segment] = []
    for i, entry in enumerate(data):
        key = f'segments[{i}]'
        entry = check_keys(entry, path, key, ('t',), ('vx', 'wz'))
        t = as_float(entry['t'], path, f'{key}.t', nonnegative=True)
        if out and t <= out[-1].t:
            raise data_error(path, f'{key}.t', f'{t:g} s does not come after the previous '
                             f'segment ({out[-1].t:g} s): times must increase')
        out.append(Segment(t, as_float(entry.get('vx', 0.0), path, f'{key}.vx'),
                           as_float(entry.get('wz', 0.0), path, f'{key}.wz')))
    return tuple(out)


def load_profile(path: str | pathlib.Path) -> tuple[Segment, ...]:
    """Read a profile file (see :func:`parse_profile`)."""
    return parse_profile(load_yaml(path), path)


class ProfilePlayer:
    """Hands out each segment once, when the clock reaches its start."""

    def __init__(self, segments: Sequence[Segment]) -> None:
        self.segments = tuple(segments)
        self._next = 0

    def due(self, t: float) -> Segment | None:
        """Return the latest segment started by ``t`` and not yet handed out, or None."""
        found = None
        while self._next < len(self.segments) and self.segments[self._next].t <= t + 1e-9:
            found = self.segments[self._next]
            self._next += 1
        return found

    def command_at(self, t: float) -> tuple[float, float] | None:
        """Return the (vx, wz) in force at ``t``; None before the first segment."""
        current = None
        for segment in self.segments:
            if segment.t > t + 1e-9:
                break
            current = (segment.vx, segment.wz)
        return current
