"""
Gait comparison: runs in, a markdown table, a JSON file of metrics and PNG figures out.

The core takes ``{label: RunRecord}`` whatever produced the records: the offline runner
(:func:`offline_configs` then :func:`run_offline`) or, later, recorded bags converted to
RunRecords. Runs are only comparable when they share their settings and parameters, so
:func:`parameter_differences` lists what differs between them and the report shows it.

Nothing here imports rclpy.
"""

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import re
from typing import Any, Callable, Iterable, Mapping, Sequence, TYPE_CHECKING

from quad_bg_sim.analysis.metrics import compute_metrics
from quad_bg_sim.analysis.run_record import RunRecord
from quad_gait.gaits import resolve_gait

if TYPE_CHECKING:       # the engine is imported by the offline runs only, when they run
    from quad_bg_sim.runner import RunConfig

# Settings every record's meta carries when the offline runner made it (a bag may lack some).
SETTINGS = ('duration_s', 'physics_step_s', 'control_period_s', 'method', 'mirrored')

# Floats this close count as equal: they are read back from files, not recomputed.
_REL_TOL = 1e-9

NOT_RECORDED = 'not recorded'

# Distances closer than this fraction of the farthest count as a tie in the summary.
_TIE = 1e-3


@dataclass(frozen=True)
class Difference:
    """
    A setting or parameter whose value is not the same in every run.

    :param name: ``model``, a key of :data:`SETTINGS` or ``parameters.<name>``
        (``parameters`` alone: some runs carry no parameters at all).
    :param values: run label -> value; None where the run does not record it.
    """

    name: str
    values: dict[str, Any]

    def describe(self) -> str:
        """Return one line: the name and each run's value."""
        shown = ', '.join(f'{label} {NOT_RECORDED if v is None else v}'
                          for label, v in self.values.items())
        return f'{self.name}: {shown}'


@dataclass
class Comparison:
    """
    What :func:`write_comparison` produced.

    :param table: the markdown table (one row per run).
    :param metrics: run label -> its metrics
        (:func:`quad_bg_sim.analysis.metrics.compute_metrics`).
    :param differences: settings and parameters that differ between the runs.
    :param files: ``table``, ``metrics``, ``body_x``, ``path_xy`` and ``angles_<label>`` ->
        the file written.
    """

    table: str
    metrics: dict[str, dict[str, Any]]
    differences: list[Difference]
    files: dict[str, Path] = field(default_factory=dict)


# -- offline runs ------------------------------------------------------------------------------
def parse_gaits(text: str) -> list[str]:
    """
    Split a comma-separated gait list (``'trot,pace'``).

    :raises ValueError: an empty list, an empty name or a name given twice.
    """
    names = [n.strip() for n in text.split(',')]
    if not text.strip() or any(not n for n in names):
        raise ValueError(f"--gaits '{text}': expected comma-separated gait names, e.g. trot,pace")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"--gaits '{text}': gait '{repeated[0]}' is given twice")
    return names


def offline_configs(gaits: Sequence[str], model: str = 'quad', duration: float = 10.0,
                    physics_step: float = 1e-3,
                    control_period: float = 2e-3) -> dict[str, 'RunConfig']:
    """
    One run configuration per gait, checked before anything runs.

    :param gaits: gait names (config/gaits.yaml of quad_gait); each becomes a run label.
    :param model: the model id every gait runs on.
    :return: gait name -> its configuration, in the order given.
    :raises ValueError: an unknown model or gait, a gait that does not fit the model, or a bad
        duration or step; the message names the input.
    """
    from quad_bg_sim.models import build_model
    from quad_bg_sim.runner import RunConfig
    if not gaits:
        raise ValueError('no gaits to compare')
    built = build_model(model)
    configs = {}
    for name in gaits:
        resolve_gait(name, built.name, built.legs)
        configs[name] = RunConfig(model=model, gait=name, duration=duration,
                                  physics_step=physics_step, control_period=control_period)
    return configs


def run_offline(configs: Mapping[str, 'RunConfig'],
                progress: Callable[[int, int, str, float], None] | None = None
                ) -> dict[str, RunRecord]:
    """
    Run the configurations in turn.

    :param progress: called as ``progress(index, count, label, fraction)`` when a run starts
        (fraction 0), about every simulated second and when it ends (fraction 1).
    :return: label -> record, in the order of ``configs``.
    """
    from quad_bg_sim.runner import run
    records = {}
    count = len(configs)
    for index, (label, config) in enumerate(configs.items()):
        last = [-1.0]

        def report(fraction: float, index: int = index, label: str = label,
                   last: list[float] = last) -> None:
            # The runner reports whole simulated seconds; the end is reported once.
            if progress is not None and fraction > last[0]:
                last[0] = fraction
                progress(index, count, label, min(fraction, 1.0))
        report(0.0)
        records[label] = run(config, report)
        report(1.0)
    return records


# -- parameter differences ---------------------------------------------------------------------
def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=_REL_TOL, abs_tol=0.0) or (
            math.isnan(a) and math.isnan(b))
    return a == b


def _all_same(values: Iterable[Any]) -> bool:
    values = list(values)
    return all(_same(values[0], v) for v in values[1:])


def _duration(record: RunRecord) -> float | None:
    if record.meta.get('duration_s') is not None:
        return float(record.meta['duration_s'])
    return float(record.t[-1] - record.t[0]) if len(record.t) > 1 else None


def parameter_differences(records: Mapping[str, RunRecord]) -> list[Difference]:
    """
    List the settings and parameters that are not the same in every run.

    Compared: the model, the run settings (:data:`SETTINGS`; a record without
    ``duration_s`` in its meta counts its sampled span) and every model parameter
    (``meta['parameters']``). A value one run does not record counts as different from a
    recorded one. The gait itself is what a comparison varies, so it is never flagged.

    :param records: run label -> record.
    :return: the differences, model first, then settings, then parameters by name.
    """
    if len(records) < 2:
        return []
    out = []

    def check(name: str, values: dict[str, Any]) -> None:
        if not _all_same(values.values()):
            out.append(Difference(name, values))

    check('model', {label: r.model for label, r in records.items()})
    for key in SETTINGS:
        values = {label: (_duration(r) if key == 'duration_s' else r.meta.get(key))
                  for label, r in records.items()}
        if any(v is not None for v in values.values()):
            check(key, values)
    tables = {label: r.meta.get('parameters') for label, r in records.items()}
    if any(t is None for t in tables.values()) and any(t is not None for t in tables.values()):
        out.append(Difference('parameters', {label: None if t is None else 'recorded'
                                             for label, t in tables.items()}))
    present = {label: t for label, t in tables.items() if t is not None}
    if len(present) >= 2:
        names = sorted({name for t in present.values() for name in t})
        for name in names:
            check(f'parameters.{name}', {label: t.get(name) for label, t in present.items()})
    return out


# -- the table ---------------------------------------------------------------------------------
def _format(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return 'n/a'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def _max(values: Mapping[str, float] | None) -> float | None:
    finite = [v for v in (values or {}).values() if v is not None and not math.isnan(v)]
    return max(finite) if finite else None


def _union(metrics: Mapping[str, Mapping[str, Any]], key: str) -> list[str]:
    # First appearance order: the legs and element classes in the models' own order.
    return list(dict.fromkeys(k for m in metrics.values() for k in (m.get(key) or {})))


def table_columns(metrics: Mapping[str, Mapping[str, Any]]
                  ) -> list[tuple[str, Callable[[Mapping[str, Any]], Any]]]:
    """
    Return the table's columns: (header, value of a run's metrics) in order.

    Dissipation (and any source other than the drives) has one column per element class and
    stance one per leg, over all runs.
    """
    def get(key: str) -> Callable[[Mapping[str, Any]], Any]:
        return lambda m: m.get(key)

    def sub(key: str, inner: str) -> Callable[[Mapping[str, Any]], Any]:
        return lambda m: (m.get(key) or {}).get(inner)

    def worst(key: str) -> Callable[[Mapping[str, Any]], Any]:
        return lambda m: _max(m.get(key))

    columns = [(name, get(name)) for name in (
        'distance_x_m', 'drift_y_m', 'heading_rad', 'mean_speed_mps')]
    columns += [('energy_net_J', sub('energy_J', 'net')),
                ('energy_positive_J', sub('energy_J', 'positive')),
                ('mechanical_work_J', get('mechanical_work_J'))]
    columns += [(f'dissipated_{role}_J', sub('dissipated_J', role))
                for role in _union(metrics, 'dissipated_J')]
    # Sources other than the motor drives (gravity in a 3D model); none in the planar models.
    columns += [(f'source_{role}_J', sub('source_J', role))
                for role in _union(metrics, 'source_J')]
    columns.append(('cost_of_transport', get('cost_of_transport')))
    columns += [(f'stance_{leg}', sub('stance_fraction', leg))
                for leg in _union(metrics, 'stance_fraction')]
    columns += [('slip_mean_mps', get('slip_mean_mps')),
                ('tracking_rms_max_rad', worst('tracking_rms_rad')),
                ('tracking_rms_stance_max_rad', worst('tracking_rms_stance_rad')),
                ('tracking_rms_swing_max_rad', worst('tracking_rms_swing_rad'))]
    return columns


def comparison_table(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """
    Return the markdown table: a header, a rule and one row per run.

    :param metrics: run label -> its metrics.
    """
    columns = table_columns(metrics)
    lines = ['| run | ' + ' | '.join(h for h, _ in columns) + ' |',
             '|---|' + '---:|' * len(columns)]
    for label, m in metrics.items():
        lines.append(f'| {label} | ' + ' | '.join(_format(f(m)) for _, f in columns) + ' |')
    return '\n'.join(lines)


def summary(metrics: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """
    Return the findings the thesis makes claims about: farthest run, lowest cost of transport.

    The thesis calls the gait that travels farthest the most energy efficient (MODEL.md 9);
    the last line says whether these runs agree.
    """
    walked = {k: m for k, m in metrics.items() if m.get('distance_x_m') is not None}
    if not walked:
        return []
    far = max(walked, key=lambda k: walked[k]['distance_x_m'])
    best = walked[far]['distance_x_m']
    # A lead of a fraction of a millimetre over 10 s is no ranking: say so.
    tied = [k for k, m in walked.items()
            if k != far and best > 0 and best - m['distance_x_m'] <= _TIE * best]
    tie = f'; {", ".join(tied)} within {_TIE:.1%}' if tied else ''
    lines = [f'Farthest: {far} ({best:.4g} m{tie}).']
    costed = {k: m['cost_of_transport'] for k, m in walked.items()
              if m.get('cost_of_transport') is not None}
    if costed:
        cheap = min(costed, key=costed.get)
        lines.append(f'Lowest cost of transport: {cheap} ({costed[cheap]:.4g}).')
        if len(costed) >= 2:
            verdict = 'holds' if cheap == far else 'does not hold'
            lines.append(f'The thesis claim "the gait that travels farthest is the most energy'
                         f' efficient" {verdict} for these runs.')
    return lines


# -- outputs -----------------------------------------------------------------------------------
def file_label(label: str) -> str:
    """Return ``label`` reduced to characters safe in a file name (bag paths carry '/')."""
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', label).strip('._') or 'run'


def _json_safe(value: Any) -> Any:
    # NaN (an RMS over no samples) is not JSON; null is.
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def check_output_dir(out: str | Path) -> Path:
    """
    Create ``out`` if needed and make sure files can be written in it.

    :raises OSError: with a message naming the directory.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / '.compare-write-test'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise OSError(f"--out '{out}': cannot write there ({exc.strerror or exc})") from None
    return out


def write_comparison(records: Mapping[str, RunRecord], out: str | Path) -> Comparison:
    """
    Write the comparison of ``records`` into directory ``out``.

    Files: ``comparison.md`` (table, findings, differences, figure list), ``metrics.json``
    (``runs``: label -> metrics and run settings; ``parameter_differences``), ``body_x.png``
    and ``path_xy.png`` (walking runs, all in one figure each) and ``angles_<label>.png`` per
    run (link angles against their references, one panel per leg).

    :param records: run label -> record; labels are the table's row names.
    :raises ValueError: no records.
    :raises OSError: ``out`` cannot be written.
    """
    if not records:
        raise ValueError('no runs to compare')
    from quad_bg_sim.analysis.plots import plot_body_x, plot_joint_angles, plot_paths

    out = check_output_dir(out)
    metrics = {}
    for label, r in records.items():
        try:
            metrics[label] = compute_metrics(r)
        except (ValueError, IndexError, KeyError) as exc:
            # A bag that lacks a topic the metrics need (energy, contacts, ...).
            raise ValueError(f'run {label}: its record lacks what the metrics need '
                             f'({type(exc).__name__}: {exc})') from None
    differences = parameter_differences(records)
    table = comparison_table(metrics)
    files: dict[str, Path] = {}
    walking = {label: r for label, r in records.items() if r.walking}
    if walking:
        files['body_x'] = plot_body_x(walking, out / 'body_x.png')
        files['path_xy'] = plot_paths(walking, out / 'path_xy.png')
    used: set[str] = set()
    for label, r in records.items():
        name, n = file_label(label), 2
        while name in used:
            name, n = f'{file_label(label)}_{n}', n + 1
        used.add(name)
        files[f'angles_{label}'] = plot_joint_angles(
            r, out / f'angles_{name}.png', title=f'{label}: link angles and references')

    runs = {label: {**metrics[label], 'settings': dict(records[label].meta)}
            for label in records}
    files['metrics'] = out / 'metrics.json'
    files['metrics'].write_text(json.dumps(_json_safe({
        'runs': runs,
        'parameter_differences': {d.name: d.values for d in differences},
    }), indent=2, default=str) + '\n', encoding='utf-8')

    lines = ['# Gait comparison', '', table, '']
    lines += summary(metrics)
    lines += ['', '## Settings and parameters', '']
    if differences:
        lines.append('These runs differ in more than their gait; compare them with care:')
        lines.append('')
        lines += [f'- {d.describe()}' for d in differences]
    else:
        lines.append('All runs share model, settings and parameters.')
    lines += ['', '## Figures', '']
    lines += [f'- {p.name}' for key, p in files.items() if key != 'metrics']
    files['table'] = out / 'comparison.md'
    files['table'].write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return Comparison(table=table, metrics=metrics, differences=differences, files=files)
