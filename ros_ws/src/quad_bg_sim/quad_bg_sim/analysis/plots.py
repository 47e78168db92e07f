"""
PNG figures of runs.

Link angles against their references (thesis Fig. 3.5, 4.6-4.10), body x against time for
several runs (Fig. 4.12) and the x-y path.
"""

import math
from pathlib import Path
from typing import Callable, Mapping, Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 (the backend must be chosen first)

from .run_record import RunRecord  # noqa: E402


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_joint_angles(record: RunRecord, path: str | Path, title: str | None = None) -> Path:
    """Each link's angle and its reference against time, one panel per leg."""
    legs = record.legs or tuple(dict.fromkeys(j.rsplit('_link', 1)[0] for j in record.joints))
    fig, axes = plt.subplots(len(legs), 1, figsize=(9, 2.2 * len(legs) + 0.8), sharex=True,
                             squeeze=False)
    for ax, leg in zip(axes[:, 0], legs):
        for i, joint in enumerate(record.joints):
            if not joint.startswith(leg + '_link'):
                continue
            line, = ax.plot(record.t, record.theta[:, i], label=f'{joint}')
            ax.plot(record.t, record.reference[:, i], '--', color=line.get_color(), lw=0.8,
                    label=f'{joint} reference')
        ax.set_ylabel(f'{leg}\nangle [rad]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='upper right', ncol=2)
    axes[-1, 0].set_xlabel('time [s]')
    fig.suptitle(title or f'{record.model} {record.gait or ""}: link angles'.strip())
    fig.tight_layout()
    return _save(fig, path)


def plot_body_x(records: Mapping[str, RunRecord], path: str | Path) -> Path:
    """Body x against time for several runs in one figure."""
    return _plot_runs(records, path, lambda rec: (rec.t, rec.body[:, 0]), 'time [s]',
                      'body x [m]', 'Distance travelled')


def plot_paths(records: Mapping[str, RunRecord], path: str | Path) -> Path:
    """Plot the x-y paths of several runs."""
    return _plot_runs(records, path, lambda rec: (rec.body[:, 0], rec.body[:, 1]), 'x [m]',
                      'y [m]', 'Body path in odom')


def _plot_runs(records: Mapping[str, RunRecord], path: str | Path,
               xy: Callable[[RunRecord], tuple], xlabel: str,
               ylabel: str, title: str) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, rec in records.items():
        ax.plot(*xy(rec), label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def commanded_path(record: RunRecord, commands: Sequence[Sequence[float]]
                   ) -> tuple[list[float], list[float], list[float], list[float]]:
    """
    Return the commanded vx and wz at the record's samples, and the path they command.

    :param commands: ``[t, vx, wz]`` in force from each t on (``cmd_vel_tracking.commands``);
        before the first, nothing is commanded (NaN) and the commanded path follows the body.
    :return: vx, wz, x, y at every sample.
    """
    vx, wz, xs, ys = [], [], [], []
    x, y, psi = (float(v) for v in record.body[0, :3]) if len(record.t) else (0.0, 0.0, 0.0)
    k, current = 0, None
    for i, t in enumerate(record.t):
        while k < len(commands) and commands[k][0] <= t + 1e-9:
            current, k = commands[k], k + 1
        if i:
            dt = t - record.t[i - 1]
            if current is None:
                x, y, psi = (float(v) for v in record.body[i, :3])
            else:
                psi += current[2] * dt
                x += current[1] * math.cos(psi) * dt
                y += current[1] * math.sin(psi) * dt
        vx.append(math.nan if current is None else current[1])
        wz.append(math.nan if current is None else current[2])
        xs.append(x)
        ys.append(y)
    return vx, wz, xs, ys


def plot_tracking(record: RunRecord, commands: Sequence[Sequence[float]],
                  path: str | Path) -> Path:
    """Commanded against achieved forward speed and yaw rate, and the two paths."""
    vx, wz, xs, ys = commanded_path(record, commands)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for ax, commanded, column, unit in ((axes[0], vx, 3, 'forward speed [m/s]'),
                                        (axes[1], wz, 5, 'yaw rate [rad/s]')):
        ax.plot(record.t, record.body[:, column], lw=0.8, label='achieved (odometry)')
        ax.plot(record.t, commanded, lw=1.5, label='commanded (clamped)')
        ax.set_xlabel('time [s]')
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[2].plot(record.body[:, 0], record.body[:, 1], label='body')
    axes[2].plot(xs, ys, '--', label='commanded')
    axes[2].set_xlabel('x [m]')
    axes[2].set_ylabel('y [m]')
    axes[2].set_aspect('equal', adjustable='datalim')
    axes[2].grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.suptitle(f'{record.model} {record.gait or ""}: velocity command tracking'.strip())
    fig.tight_layout()
    return _save(fig, path)
