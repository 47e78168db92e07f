"""The sim node's run statistics: latency percentiles, and their JSON."""

from collections import deque
from dataclasses import dataclass, field
import json

import numpy as np


@dataclass
class Percentiles:
    """A bounded window of samples and its percentiles (for the node's run report)."""

    size: int = 20000
    values: deque = field(default_factory=deque)

    def add(self, value: float) -> None:
        """Add one sample, dropping the oldest beyond ``size``."""
        self.values.append(float(value))
        if len(self.values) > self.size:
            self.values.popleft()

    def summary(self, scale: float = 1.0) -> dict[str, float | int | None]:
        """n, p50, p99 and max of the window, times ``scale``."""
        if not self.values:
            return {'n': 0, 'p50': None, 'p99': None, 'max': None}
        a = np.asarray(self.values) * scale
        return {'n': int(a.size), 'p50': float(np.percentile(a, 50)),
                'p99': float(np.percentile(a, 99)), 'max': float(a.max())}


def stats_json(stats: dict) -> str:
    """Dump the node's run statistics as JSON."""
    return json.dumps(stats, default=jsonable)


def jsonable(value):
    """Return a JSON form of a value json cannot write (numpy numbers, tuples, sets)."""
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (tuple, set)):
        return list(value)
    return str(value)
