"""
PNG figures of a sweep's results (matplotlib, Agg).

A metric against one parameter (each point, and the mean +- sd over the other parameters at
each value, or in bins when the values do not repeat), a heat map of a metric over two
parameters (the mean over the rest), and the Pareto front of speed against cost of transport.
Failed rows are left out. One line (or panel) per gait when the study has several.
"""

import math
from pathlib import Path
import re
from typing import Any, Mapping, Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 (the backend must be chosen first)
import numpy as np  # noqa: E402

# More distinct values than this on an axis: the values are binned.
MAX_LEVELS = 12
BINS = 8


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _ok(rows: Sequence[Mapping[str, Any]], *names: str) -> list[Mapping[str, Any]]:
    out = []
    for r in rows:
        if r.get('error'):
            continue
        if all(r.get(n) is not None and math.isfinite(float(r[n])) for n in names):
            out.append(r)
    return out


def _gaits(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    return list(dict.fromkeys(str(r.get('gait', '')) for r in rows))


def _levels(values: np.ndarray, log: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Return (level of each value, the levels' centres): the distinct values, or bins."""
    distinct = np.unique(values)
    if len(distinct) <= MAX_LEVELS:
        return np.searchsorted(distinct, values), distinct
    lo, hi = float(values.min()), float(values.max())
    if log and lo > 0:
        edges = np.geomspace(lo, hi, BINS + 1)
        centres = np.sqrt(edges[:-1] * edges[1:])
    else:
        edges = np.linspace(lo, hi, BINS + 1)
        centres = (edges[:-1] + edges[1:]) / 2
    return np.clip(np.searchsorted(edges, values, side='right') - 1, 0, BINS - 1), centres


def plot_metric_vs_parameter(rows: Sequence[Mapping[str, Any]], parameter: str, metric: str,
                             path: str | Path, log: bool = False, ax=None) -> Path | None:
    """
    Plot ``metric`` against ``parameter``: every run, and mean +- sd at each value (or bin).

    :param log: a log scale for the parameter.
    :param ax: draw into this axes (then nothing is saved and None is returned).
    """
    rows = _ok(rows, parameter, metric)
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for gait in _gaits(rows):
        sub = [r for r in rows if str(r.get('gait', '')) == gait]
        x = np.array([float(r[parameter]) for r in sub])
        y = np.array([float(r[metric]) for r in sub])
        level, centres = _levels(x, log)
        mean = np.array([y[level == k].mean() if np.any(level == k) else np.nan
                         for k in range(len(centres))])
        sd = np.array([y[level == k].std() if np.any(level == k) else np.nan
                       for k in range(len(centres))])
        line, = ax.plot(centres, mean, '-o', ms=3, label=f'{gait} mean' if gait else 'mean')
        ax.fill_between(centres, mean - sd, mean + sd, color=line.get_color(), alpha=0.2,
                        lw=0)
        ax.scatter(x, y, s=6, color=line.get_color(), alpha=0.35)
    if log:
        ax.set_xscale('log')
    ax.set_xlabel(parameter)
    ax.set_ylabel(metric)
    ax.grid(True, alpha=0.3)
    if rows:
        ax.legend(fontsize=7, title='± sd over the other parameters', title_fontsize=7)
    if not own:
        return None
    ax.set_title(f'{metric} against {parameter}', fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_heatmap(rows: Sequence[Mapping[str, Any]], px: str, py: str, metric: str,
                 path: str | Path, log_x: bool = False, log_y: bool = False) -> Path:
    """Plot the mean of ``metric`` over the other parameters on a plane, a panel per gait."""
    rows = _ok(rows, px, py, metric)
    gaits = _gaits(rows) or ['']
    fig, axes = plt.subplots(1, len(gaits), figsize=(4.6 * len(gaits), 3.8), squeeze=False)
    for ax, gait in zip(axes[0], gaits):
        sub = [r for r in rows if str(r.get('gait', '')) == gait]
        if not sub:
            continue
        x = np.array([float(r[px]) for r in sub])
        y = np.array([float(r[py]) for r in sub])
        z = np.array([float(r[metric]) for r in sub])
        ix, cx = _levels(x, log_x)
        iy, cy = _levels(y, log_y)
        grid = np.full((len(cy), len(cx)), np.nan)
        for j in range(len(cy)):
            for i in range(len(cx)):
                cell = z[(ix == i) & (iy == j)]
                if cell.size:
                    grid[j, i] = cell.mean()
        image = ax.imshow(grid, origin='lower', aspect='auto', cmap='viridis')
        ax.set_xticks(range(len(cx)), [f'{v:.3g}' for v in cx], fontsize=7, rotation=45)
        ax.set_yticks(range(len(cy)), [f'{v:.3g}' for v in cy], fontsize=7)
        ax.set_xlabel(px)
        ax.set_ylabel(py)
        ax.set_title(f'{gait}: {metric}' if gait else metric, fontsize=9)
        fig.colorbar(image, ax=ax, shrink=0.85)
    fig.tight_layout()
    return _save(fig, path)


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """
    Return the (speed, cost) points no other beats on both, by index, sorted by speed.

    Beaten: another point is at least as fast and strictly cheaper, or faster and as cheap.
    """
    order = sorted(range(len(points)), key=lambda i: (-points[i][0], points[i][1]))
    front, best_cost = [], math.inf
    for i in order:
        if points[i][1] < best_cost:
            front.append(i)
            best_cost = points[i][1]
    return sorted(front, key=lambda i: points[i][0])


def plot_pareto(rows: Sequence[Mapping[str, Any]], path: str | Path,
                speed: str = 'mean_speed_mps', cost: str = 'cost_of_transport') -> Path:
    """Plot cost of transport against speed for every run, and each gait's Pareto front."""
    rows = [r for r in _ok(rows, speed, cost) if float(r[cost]) > 0]
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for gait in _gaits(rows):
        sub = [r for r in rows if str(r.get('gait', '')) == gait]
        pts = [(float(r[speed]), float(r[cost])) for r in sub]
        scatter = ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=10, alpha=0.5,
                             label=gait or 'runs')
        front = pareto_front(pts)
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], '-',
                color=scatter.get_facecolor()[0][:3], lw=1.5)
    ax.set_xlabel(f'{speed} (higher is better)')
    ax.set_ylabel(f'{cost} (lower is better)')
    ax.set_yscale('log')
    ax.set_title('Pareto front: speed against cost of transport', fontsize=9)
    ax.grid(True, alpha=0.3, which='both')
    if rows:
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def _file(name: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', name)


def write_plots(study, rows: Sequence[Mapping[str, Any]], folder: str | Path,
                metrics: Sequence[str] | None = None) -> list[Path]:
    """
    Write a study's plots into ``folder``; return their paths.

    For each metric (default: the study's, up to six): ``<metric>.png``, the metric against each
    parameter (one panel each), and ``heatmap_<metric>.png`` over the first two parameters;
    ``pareto.png`` when speed and cost of transport are kept.
    """
    folder = Path(folder)
    names = list(study.parameter_names)
    logs = {a.name: a.log for a in study.parameters}
    chosen = [m for m in (metrics or study.metrics) if _ok(rows, m)]
    if metrics is None:
        chosen = chosen[:6]
    out = []
    for metric in chosen:
        cols = min(3, len(names))
        nrows = math.ceil(len(names) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(4.4 * cols, 3.3 * nrows), squeeze=False)
        for ax, name in zip(axes.flat, names):
            plot_metric_vs_parameter(rows, name, metric, '', logs[name], ax=ax)
        for ax in list(axes.flat)[len(names):]:
            ax.set_visible(False)
        fig.suptitle(f'{study.name}: {metric}', fontsize=10)
        fig.tight_layout()
        out.append(_save(fig, folder / f'{_file(metric)}.png'))
        if len(names) >= 2:
            out.append(plot_heatmap(rows, names[0], names[1], metric,
                                    folder / f'heatmap_{_file(metric)}.png',
                                    logs[names[0]], logs[names[1]]))
    if 'mean_speed_mps' in study.metrics and 'cost_of_transport' in study.metrics:
        out.append(plot_pareto(rows, folder / 'pareto.png'))
    return out
