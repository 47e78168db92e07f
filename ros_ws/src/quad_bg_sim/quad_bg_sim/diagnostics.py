"""
The simulator's health as diagnostic statuses: what the node publishes on ``/diagnostics``.

Pure (no rclpy): :func:`sim_statuses` turns a :class:`Snapshot` of the node's counters, taken
about once a wall second, into :class:`Status` values; the node turns them into
diagnostic_msgs/DiagnosticStatus. Four statuses, named ``<node>: real time``,
``<node>: commands``, ``<node>: watchdog`` and ``<node>: energy``; each level is OK, WARN or
ERROR by the rules of its function below, judged on what happened since the previous snapshot
(the counts in the key-values are cumulative since the start).
"""

from dataclasses import dataclass, field
import math
from typing import Mapping, Sequence

OK, WARN, ERROR = 0, 1, 2
# Achieved real-time factor below this fraction of the requested one (a paced run): WARN.
RTF_WARN_FRACTION = 0.9
# Instantaneous power-balance residual (relative): zero up to rounding when the junction
# structure conserves power. Above WARN: suspicious; above ERROR, or not finite: broken.
RESIDUAL_WARN = 1e-6
RESIDUAL_ERROR = 1e-3
# s of simulation time before the cumulative energy balance is judged (little has flowed yet).
BALANCE_AFTER_S = 1.0


@dataclass(frozen=True)
class Status:
    """One diagnostic status: level (OK, WARN, ERROR), name, message, key-values."""

    level: int
    name: str
    message: str
    values: tuple[tuple[str, str], ...]


@dataclass
class Snapshot:
    """
    The simulator's counters at one instant.

    :param wall: monotonic wall time, s.
    :param sim_s: simulation time, s.
    :param state: ``running``, ``paused`` or ``waiting`` (the clock held at t = 0).
    :param real_time_factor: requested; 0 = lockstep.
    :param ticks: physics ticks since the start.
    :param overruns: re-anchors (the loop fell too far behind real time).
    :param late_commands: ticks whose command answered an older state.
    :param accepted: commands accepted.
    :param rejected: per problem kind, commands rejected or (``over_limit``) clamped.
    :param current_limit: A.
    :param has_command: a valid command has arrived since the start (or reset).
    :param tripped: the watchdog holds the currents at zero.
    :param trips: watchdog trips since the start.
    :param watchdog_timeout: s.
    :param residual: the latest power-balance residual (relative).
    :param energies: cumulative energies by plant group, J.
    :param stored_change: change of the stored energy since the start, J.
    :param energy_tolerance: relative energy-balance error above which the run is inaccurate.
    :param integrator_failures: since the start.
    """

    wall: float
    sim_s: float
    state: str
    real_time_factor: float
    ticks: int
    overruns: int
    late_commands: int
    accepted: int
    rejected: Mapping[str, int]
    current_limit: float
    has_command: bool
    tripped: bool
    trips: int
    watchdog_timeout: float
    residual: float
    energies: Mapping[str, float] = field(default_factory=dict)
    stored_change: float = 0.0
    energy_tolerance: float = 1e-3
    integrator_failures: int = 0


def energy_balance(energies: Mapping[str, float], stored_change: float) -> float:
    """
    Return the relative energy-balance error of cumulative energies (0 when nothing flowed).

    Drive and external sources in, dissipation and the stored change out, over the largest.
    """
    net = sum(v for k, v in energies.items() if k.startswith('drive_'))
    external = sum(v for k, v in energies.items() if k.startswith('source_'))
    dissipated = [v for k, v in energies.items() if k.startswith('dissipated_')]
    throughput = max(abs(net), abs(stored_change), sum(abs(v) for v in dissipated))
    balance = net + external - stored_change - sum(dissipated)
    return abs(balance) / throughput if throughput > 0 else 0.0


def _kv(pairs: Sequence[tuple[str, object]]) -> tuple[tuple[str, str], ...]:
    def text(v: object) -> str:
        if isinstance(v, float):
            return f'{v:.6g}'
        return str(v)
    return tuple((k, text(v)) for k, v in pairs)


def real_time_status(prefix: str, now: Snapshot, before: Snapshot | None) -> Status:
    """
    Real time: OK on pace; WARN when a paced run re-anchored or fell below the pace.

    The achieved factor is simulated over wall seconds since the previous snapshot; a lockstep
    run has no pace to keep (OK), nor has a paused or waiting one.
    """
    achieved = None
    new_overruns = 0
    if before is not None and now.wall > before.wall:
        achieved = (now.sim_s - before.sim_s) / (now.wall - before.wall)
        new_overruns = now.overruns - before.overruns
    rtf = now.real_time_factor
    values = _kv([('achieved real-time factor', 'n/a' if achieved is None else achieved),
                  ('requested real-time factor', 'lockstep' if rtf == 0 else rtf),
                  ('state', now.state), ('simulation time s', now.sim_s),
                  ('ticks', now.ticks), ('overruns (re-anchored)', now.overruns),
                  ('late commands', now.late_commands),
                  ('integrator failures', now.integrator_failures)])
    name = f'{prefix}: real time'
    if now.state != 'running':
        return Status(OK, name, now.state, values)
    if new_overruns > 0:
        return Status(WARN, name, f'{new_overruns} re-anchor(s) behind real time', values)
    if rtf > 0 and achieved is not None and achieved < RTF_WARN_FRACTION * rtf:
        return Status(WARN, name, f'behind: real-time factor {achieved:.3g} of {rtf:g}', values)
    if rtf == 0:
        return Status(OK, name, 'lockstep' if achieved is None else
                      f'lockstep, real-time factor {achieved:.3g}', values)
    return Status(OK, name, 'on pace', values)


def commands_status(prefix: str, now: Snapshot, before: Snapshot | None) -> Status:
    """Commands: WARN when commands were rejected or clamped since the previous snapshot."""
    total = sum(now.rejected.values())
    recent = total - (sum(before.rejected.values()) if before is not None else 0)
    values = _kv([('accepted', now.accepted), ('current limit A', now.current_limit)]
                 + [(f'rejected {k}' if k != 'over_limit' else 'clamped over_limit', n)
                    for k, n in sorted(now.rejected.items())])
    name = f'{prefix}: commands'
    if recent > 0:
        kinds = sorted(k for k, n in now.rejected.items()
                       if n > (before.rejected.get(k, 0) if before is not None else 0))
        return Status(WARN, name, f'{recent} bad command(s) in the last period ('
                      f'{", ".join(kinds)})', values)
    return Status(OK, name, 'all accepted' if total == 0 else 'accepted (earlier ones were not)',
                  values)


def watchdog_status(prefix: str, now: Snapshot) -> Status:
    """Watchdog: WARN while it holds the currents at zero, or before any command arrived."""
    values = _kv([('state', 'tripped' if now.tripped else
                   ('no command yet' if not now.has_command else 'ok')),
                  ('trips', now.trips), ('timeout s', now.watchdog_timeout)])
    name = f'{prefix}: watchdog'
    if not now.has_command:
        return Status(WARN, name, 'no motor_currents yet: currents zero', values)
    if now.tripped:
        return Status(WARN, name, f'tripped: no valid motor_currents for '
                      f'{now.watchdog_timeout:g} s, currents zero', values)
    return Status(OK, name, 'commands arriving', values)


def energy_status(prefix: str, now: Snapshot) -> Status:
    """
    Energy: the power-balance residual and the cumulative energy balance.

    ERROR: the residual is not finite or above :data:`RESIDUAL_ERROR`. WARN: above
    :data:`RESIDUAL_WARN`, or (after :data:`BALANCE_AFTER_S`) the cumulative energy-balance
    error above the model's tolerance.
    """
    balance = energy_balance(now.energies, now.stored_change)
    values = _kv([('power balance residual', now.residual),
                  ('energy balance error', balance),
                  ('energy tolerance', now.energy_tolerance),
                  ('stored change J', now.stored_change)])
    name = f'{prefix}: energy'
    r = now.residual
    if not math.isfinite(r) or r > RESIDUAL_ERROR:
        return Status(ERROR, name, f'power balance residual {r:.3g}: the plant is broken',
                      values)
    if r > RESIDUAL_WARN:
        return Status(WARN, name, f'power balance residual {r:.3g} above {RESIDUAL_WARN:g}',
                      values)
    judged = now.sim_s >= BALANCE_AFTER_S
    if not math.isfinite(balance) or (judged and balance > now.energy_tolerance):
        return Status(WARN, name, f'energy balance error {balance:.3g} above the tolerance '
                      f'{now.energy_tolerance:g}: use a smaller physics step', values)
    return Status(OK, name, 'power balanced', values)


def sim_statuses(prefix: str, now: Snapshot, before: Snapshot | None) -> list[Status]:
    """Return the four statuses of the simulator (``prefix``: the node's name)."""
    return [real_time_status(prefix, now, before), commands_status(prefix, now, before),
            watchdog_status(prefix, now), energy_status(prefix, now)]
