"""
One design point run through the offline runner: the row of the results table.

:func:`run_point` builds the point's RunConfig with :func:`quad_bg_sim.settings.build_run_config`
(the construction ``simulate`` uses), so its metrics are those of
``simulate --model M --gait G --duration D --set NAME=VALUE ... --json``, bit for bit. A point
that fails (a diverging run, a parameter the model refuses) becomes a row with its one-line
error: a worker never raises for a point. :func:`run_chunk` runs a list of points (one task of a
backend); it is top level, so it pickles by reference.

The compiled kernel of the model comes from the code cache (``QUAD_BG_SIM_CACHE`` or
``~/.cache/quad_bg_sim``): :func:`prepare` builds it once in the parent before the workers
start, and every worker process then loads it (once per process) instead of compiling it.
"""

from functools import lru_cache
import math
from pathlib import Path
import subprocess
import time
from typing import Any, Iterable, Mapping

from .study import DERIVED, GAIT_COLUMN, I2R_ROLES, point_settings, Study
from ..errors import SimulationError

ROW_TAIL = ('wall_s', 'git_commit', 'error')


def columns(study: Study) -> tuple[str, ...]:
    """Return the columns of a result row, in order."""
    return ('index',) + study.input_columns + study.metrics + ROW_TAIL


def flatten_metrics(metrics: Mapping[str, Any], prefix: str = '') -> dict[str, float | None]:
    """
    Return the numeric entries of a metrics dictionary, nested ones with dotted names.

    Strings, booleans and lists are left out; None stays None.
    """
    out: dict[str, float | None] = {}
    for key, value in metrics.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten_metrics(value, name + '.'))
        elif value is None:
            out[name] = None
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[name] = float(value)
    return out


def derived_metrics(flat: Mapping[str, float | None]) -> dict[str, float | None]:
    """Return the derived metrics (quad_bg_sim.sweep.study.DERIVED) of flattened metrics."""
    dissipated = {k: v for k, v in flat.items() if k.startswith('dissipated_J.')}
    i2r = sum(float(dissipated.get(f'dissipated_J.{r}') or 0.0) for r in I2R_ROLES)
    total = sum(float(v or 0.0) for v in dissipated.values())
    distance, energy = flat.get('distance_x_m'), flat.get('energy_J.positive')
    per_joule = distance / energy if distance is not None and energy else None
    out = {'distance_per_joule_m_per_J': per_joule, 'i2r_J': i2r,
           'i2r_share': i2r / total if total else None}
    assert set(out) == set(DERIVED)
    return out


def run_metrics(metrics: Mapping[str, Any]) -> dict[str, float | None]:
    """Return every metric column of a run's metrics dictionary (flattened and derived)."""
    flat = flatten_metrics(metrics)
    flat.update(derived_metrics(flat))
    return flat


@lru_cache(maxsize=1)
def git_commit() -> str:
    """
    Return the commit of the sources this package was built from, or '' outside a checkout.

    ``-dirty`` is appended when tracked files have changes.
    """
    here = str(Path(__file__).resolve().parent)
    try:
        head = subprocess.run(['git', '-C', here, 'rev-parse', '--short=12', 'HEAD'],
                              capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return ''
        status = subprocess.run(['git', '-C', here, 'status', '--porcelain',
                                 '--untracked-files=no'],
                                capture_output=True, text=True, timeout=10)
        dirty = '-dirty' if status.returncode == 0 and status.stdout.strip() else ''
        return head.stdout.strip() + dirty
    except (OSError, subprocess.SubprocessError):
        return ''


def point_config(study: Study, point: Mapping[str, Any], record_duration: float | None = 0.0):
    """Return the RunConfig of one point (the construction ``simulate`` uses)."""
    from ..bondgraph.integrate import DEFAULT_METHOD
    from ..settings import build_run_config
    gait = point.get(GAIT_COLUMN, study.gait)
    return build_run_config(
        model=study.model, gait=gait, duration=study.duration,
        physics_step=study.physics_step, control_period=study.control_period,
        method=study.method or DEFAULT_METHOD, settings=point_settings(study, point),
        mirrored=study.mirrored, record_duration=record_duration, profile=study.profile,
        heading_hold=study.heading_hold, source=f'{study.path}: point',
        profile_name='cmd_vel')


def _one_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if isinstance(exc, (SimulationError, ValueError)) \
        else f'{type(exc).__name__}: {text}'


def run_point(study: Study, point: Mapping[str, Any], index: int = -1) -> dict[str, Any]:
    """
    Run one design point; return its row (every column of :func:`columns`).

    Never raises for the point itself: a failure is the row's ``error`` (one line) with the
    metrics None.
    """
    from ..runner import run_streamed
    row: dict[str, Any] = {'index': int(index), GAIT_COLUMN: point.get(GAIT_COLUMN, study.gait)}
    for name in study.parameter_names:
        row[name] = float(point[name])
    start = time.perf_counter()
    error = ''
    values: dict[str, float | None] = {}
    try:
        config = point_config(study, point)
        _, metrics = run_streamed(config)
        values = run_metrics(metrics)
        bad = [m for m in ('energy_balance_rel', 'distance_x_m')
               if values.get(m) is not None and not math.isfinite(values[m])]
        if bad:
            error = f'the run diverged: {bad[0]} = {values[bad[0]]}'
    except (SimulationError, ValueError, ArithmeticError, FloatingPointError) as exc:
        error = _one_line(exc)
    except Exception as exc:  # noqa: B902 - a point never stops the sweep; recorded instead
        error = _one_line(exc)
    for name in study.metrics:
        row[name] = None if error else values.get(name)
    row['wall_s'] = time.perf_counter() - start
    row['git_commit'] = git_commit()
    row['error'] = error
    return row


def run_chunk(study: Study, indexed_points: Iterable[tuple[int, Mapping[str, Any]]]
              ) -> list[dict[str, Any]]:
    """Run a chunk of (index, point) pairs in turn; return their rows in the same order."""
    return [run_point(study, point, index) for index, point in indexed_points]


def prepare(study: Study) -> None:
    """
    Derive and compile the study's model into the code cache once, before the workers start.

    Each gait's servo and schedule are checked too. Errors propagate (the sweep's bad input).
    """
    from ..models import build_model
    from ..plant import Plant
    model = build_model(study.model)
    Plant(model, physics_step=study.physics_step, method=_method(study))


def _method(study: Study) -> str:
    from ..bondgraph.integrate import DEFAULT_METHOD
    return study.method or DEFAULT_METHOD
