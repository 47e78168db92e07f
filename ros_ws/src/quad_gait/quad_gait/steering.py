"""
Closed-loop steering: a velocity command and odometry to modulated gait schedules (MODEL.md 13).

The thesis polynomials stay the shape of every step; three factors modulate them:

- the stride factor ``s`` of each side scales every link's excursion about its cycle mean ``m``:
  θ = θ₀(φ) + (s − 1)(θ₀(φ) − m), so s = 1 is the schedule itself (bit for bit) and s = 0 holds
  the leg still at its mean pose;
- the frequency factor ``k`` warps the schedule's phase φ: dφ/dt = k · T₀/T;
- left and right strides differ by ±Δ to yaw.

A change of gait (:meth:`Steering.change_gait`) goes through the standing pose: from the next
boundary the strides go to zero over a step, then the mean pose moves from the old gait's to the
new one's over a step (the gaits give their legs different patterns, so the cycle means differ),
then the new gait starts at its phase zero with the strides growing from zero over a step.

New targets are taken only at step boundaries (φ a multiple of the step period) and reached
over the next step along a smoothstep, S(x) = 3x² − 2x³, which starts and ends with zero slope:
the reference angle and its rate stay continuous (C¹), and the accelerations the servo's
feed-forward uses stay bounded. The targets come from the command (feed-forward through the
gait's no-slip speed) and from what the odometry measured over the last step (an integral
loop on speed; for heading hold, a loop from heading and sideways offset to Δ).

Pure: no ROS. The offline runner and the gait node call the same object.
"""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from quad_gait.config import as_float, check_keys, config_path, load_yaml
from quad_gait.gaits import Gait, split_joint

STEERING_FILE = 'steering.yaml'
HEADING_HOLD_MODES = ('auto', 'on', 'off')


def _smooth(x: float) -> tuple[float, float, float]:
    """Smoothstep S(x) = 3x² − 2x³ on [0, 1] and its first two derivatives (1 beyond)."""
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x), 6.0 - 12.0 * x


@dataclass(frozen=True)
class SteeringGains:
    """
    The steering loops' settings (config/steering.yaml); every loop acts at step boundaries.

    :param max_stride: largest stride factor of a side (1 is the thesis' excursion).
    :param max_frequency: largest step-frequency factor (1 is the thesis' step period).
    :param speed_integral: stride·frequency added per step per unit relative speed error.
    :param yaw_rate_integral: Δ added per step per rad/s of yaw-rate error.
    :param heading_gain: yaw rate commanded per rad of heading error, 1/s.
    :param lateral_gain: heading correction (rad) per m of sideways offset, before the atan.
    :param yaw_feedforward: the fraction of the no-slip yaw rate a stride difference achieves.
    :param difference_rate: largest change of Δ from one step to the next.
    :param max_difference: largest Δ (each side stays within min_stride .. max_stride too).
    :param min_stride: smallest stride of a walking side: below it Link1's excursion is within
        the contact hysteresis and the leg's stance state freezes (MODEL.md 8).
    """

    max_stride: float = 1.25
    max_frequency: float = 1.5
    speed_integral: float = 0.6
    yaw_rate_integral: float = 0.5
    heading_gain: float = 0.5
    lateral_gain: float = 2.0
    yaw_feedforward: float = 0.15
    max_difference: float = 0.6
    difference_rate: float = 0.15
    min_stride: float = 0.15


def load_steering_gains(path: str | None = None) -> SteeringGains:
    """
    Read the steering settings.

    :param path: the YAML file; None the package's config/steering.yaml.
    :raises ValueError: a bad file, naming the file and the key.
    """
    path = config_path(STEERING_FILE) if path is None else path
    names = tuple(SteeringGains.__dataclass_fields__)
    data = check_keys(load_yaml(path), path, '', (), names)
    return SteeringGains(**{k: as_float(v, path, k, positive=True) for k, v in data.items()})


def no_slip_speed(gait: Gait, joints: Sequence[str], link_lengths: dict[str, float],
                  samples_per_slot: int = 400) -> float:
    """
    Return the body speed the gait's schedules give if no stance foot slips, m/s (cycle mean).

    A foot is in stance while its Link1 retracts (MODEL.md 8); the body then moves forward at
    the foot's backward speed relative to the hip, x = Σ L_k sin θ_k (absolute link angles).
    With several feet in stance the mean of their speeds is taken; with none, zero.

    :param link_lengths: joint -> link length, m.
    """
    joints = tuple(joints)
    legs: dict[str, list[int]] = {}
    for i, joint in enumerate(joints):
        legs.setdefault(split_joint(joint)[0], []).append(i)
    length = np.array([float(link_lengths[j]) for j in joints])
    n = gait.n_slots * samples_per_slot
    total = 0.0
    for k in range(n):
        theta, rate, _ = gait.reference((k + 0.5) * gait.period / samples_per_slot, joints)
        foot = length * np.cos(theta) * rate
        speeds = [-float(foot[idx].sum()) for idx in legs.values() if rate[idx[0]] < 0.0]
        total += sum(speeds) / len(speeds) if speeds else 0.0
    return total / n


def cycle_mean(gait: Gait, joints: Sequence[str], samples_per_slot: int = 200) -> np.ndarray:
    """Return each joint's mean reference angle over the gait's cycle, rad (the rest pose)."""
    ts = (np.arange(gait.n_slots * samples_per_slot) + 0.5) * gait.period / samples_per_slot
    return np.mean([gait.reference(t, joints)[0] for t in ts], axis=0)


def _side(joint: str) -> float:
    leg = split_joint(joint)[0]
    return -1.0 if leg.endswith('left') else 1.0 if leg.endswith('right') else 0.0


@dataclass(frozen=True)
class Envelope:
    """
    The commands the geometry and the schedules allow (from :func:`no_slip_speed`).

    ``vx_max`` is the no-slip speed at the largest stride and frequency; ``wz_max`` the no-slip
    yaw rate of the largest stride difference at ``vx_max / 2``, times ``yaw_feedforward`` (the
    feet must slip to yaw, since the front and rear feet hold the body sideways).
    """

    nominal_speed: float
    vx_max: float
    wz_max: float
    turning: bool

    def clamp(self, vx: float, wz: float) -> tuple[tuple[float, float], list[str]]:
        """
        Return the command inside the envelope and the fields that were outside it.

        :raises ValueError: a non-finite field (named).
        """
        for name, value in (('linear.x', vx), ('angular.z', wz)):
            if not math.isfinite(value):
                raise ValueError(f'{name} = {value!r} is not finite')
        clamped = []
        cvx = min(max(vx, 0.0), self.vx_max)
        if cvx != vx:
            clamped.append(f'linear.x {vx:g} m/s outside 0 .. {self.vx_max:.3f}')
        cwz = min(max(wz, -self.wz_max), self.wz_max) if cvx > 0.0 else 0.0
        if cwz != wz:
            clamped.append(f'angular.z {wz:g} rad/s: this model cannot turn' if not self.turning
                           else f'angular.z {wz:g} rad/s: no turning in place (a side cannot '
                           'step backwards)' if cvx <= 0.0
                           else f'angular.z {wz:g} rad/s outside ±{self.wz_max:.3f}')
        return (cvx, cwz), clamped

    def describe(self) -> str:
        """Return one line for the logs."""
        turn = f', yaw rate up to ±{self.wz_max:.3f} rad/s' if self.turning else ', no turning'
        return (f'no-slip speed {self.nominal_speed:.3f} m/s at the thesis stride; commands '
                f'vx 0 .. {self.vx_max:.3f} m/s{turn}')


class Steering:
    """
    Modulated references of one gait for a velocity command and the measured body state.

    :param gait: the gait.
    :param joints: the joint order of every call.
    :param nominal_speed: :func:`no_slip_speed` of the gait, m/s.
    :param half_track: half the distance between the left and right feet, m (0: the legs are
        in one plane, as in the bipeds: forward commands only).
    :param gains: the loops' settings.
    :param scale: schedule time per clock second at frequency 1 (T₀/T).
    :param start_delay: the clock time of the schedule's φ = 0, s.
    """

    def __init__(self, gait: Gait, joints: Sequence[str], nominal_speed: float,
                 half_track: float, gains: SteeringGains | None = None, scale: float = 1.0,
                 start_delay: float = 0.0) -> None:
        self.gait, self.joints = gait, tuple(joints)
        self.gains = gains or SteeringGains()
        self.scale, self.start_delay = float(scale), float(start_delay)
        self.half_track = float(half_track)
        self.side = np.array([_side(j) for j in self.joints])
        self.mean = cycle_mean(gait, self.joints)
        self.envelope = self._envelope(nominal_speed)
        # Phase clock: one segment from (t0, phi0) with the frequency going k0 -> k1 over the
        # clock time blend (which covers exactly one step of phase), then k1.
        self._t0, self._phi0, self._blend = self.start_delay, 0.0, 0.0
        self._k0 = self._k1 = 1.0
        # Strides: (left, right) going from s0 to s1 over the step of phase from phi0.
        self._s0 = self._s1 = (1.0, 1.0)
        self._next = gait.period            # the next step boundary, in phase
        self.active = False
        self._started = False
        self.heading_hold = False
        self.command = (0.0, 0.0)           # (vx, wz) after clamping
        self.nominal = True                 # no speed command: stride 1 at frequency 1
        self._gain = 1.0                    # stride x frequency
        self._difference = 0.0              # stride difference
        self._speed_i = self._yaw_i = 0.0
        self._target_w: float | None = None
        self._mark: tuple[float, float, float, float] | None = None   # t, x, y, psi at a boundary
        self._line: tuple[float, float, float] | None = None          # x, y, heading of the line
        self._psi_ref = 0.0                 # the commanded heading: ∫ wz dt from the start
        self._t_ref: float | None = None
        self._psi_prev: float | None = None
        self._psi_turns = 0.0
        self.achieved = (math.nan, math.nan)   # vx, wz measured over the last step
        # A gait change under way: (gait, its no-slip speed, its cycle mean); and while the
        # rest pose moves from one gait's mean to the other's, (from, to) over the step.
        self._switch: tuple[Gait, float, np.ndarray] | None = None
        self._pose: tuple[np.ndarray, np.ndarray] | None = None

    def _envelope(self, nominal_speed: float) -> 'Envelope':
        g = self.gains
        v0 = float(nominal_speed)
        turning = self.half_track > 0.0 and bool(np.any(self.side))
        wz = (g.yaw_feedforward * v0 * 2.0 * g.max_difference / (2.0 * self.half_track)
              if turning else 0.0)
        return Envelope(v0, v0 * g.max_stride * g.max_frequency, wz, turning)

    # -- commands -----------------------------------------------------------------------------
    def clamp(self, vx: float, wz: float) -> tuple[tuple[float, float], list[str]]:
        """Return the command inside the envelope (see :meth:`Envelope.clamp`)."""
        return self.envelope.clamp(vx, wz)

    def set_command(self, vx: float, wz: float) -> list[str]:
        """
        Command a forward speed and yaw rate; steering is active from now on.

        :return: what was clamped (empty: nothing), one phrase per field.
        :raises ValueError: a non-finite field.
        """
        command, clamped = self.clamp(float(vx), float(wz))
        if command[1] != self.command[1]:
            # A new line (or arc) starts at the next boundary; what the yaw-rate integral
            # learned belongs to the old yaw rate.
            self._line, self._yaw_i = None, 0.0
        self.command = command
        self.active, self.nominal = True, False
        return clamped

    def hold_heading(self, on: bool = True) -> None:
        """Close the heading loop (with the nominal command if none was given)."""
        self.heading_hold = bool(on)
        if on and not self.active:
            self.active = True

    def change_gait(self, gait: Gait, nominal_speed: float) -> None:
        """
        Walk on with ``gait``, through the standing pose (see the module docstring).

        The change starts at the next step boundary and takes three steps: to rest, to the new
        gait's rest pose, and the new gait's first step. The command and the heading loop carry
        on with the new gait.

        :param gait: the new gait, for the same joints and with the same step period.
        :param nominal_speed: its :func:`no_slip_speed`, m/s.
        :raises ValueError: a change is already under way, or the step periods differ.
        """
        if self._switch is not None:
            raise ValueError(f'a change to {self._switch[0].name!r} is under way')
        if gait.period != self.gait.period:
            raise ValueError(f'its step period ({gait.period:g} s) is not that of '
                             f'{self.gait.name!r} ({self.gait.period:g} s)')
        self._switch = (gait, float(nominal_speed), cycle_mean(gait, self.joints))
        self.active = True

    @property
    def changing_gait(self) -> bool:
        """True from :meth:`change_gait` until the new gait walks."""
        return self._switch is not None

    # -- the phase clock ------------------------------------------------------------------------
    def _phase(self, t: float) -> tuple[float, float, float]:
        """Phase, its rate and its second derivative at clock time ``t``."""
        dt = t - self._t0
        c = self.scale
        if self._k0 == self._k1:
            return self._phi0 + c * self._k0 * dt, c * self._k0, 0.0
        d, dk = self._blend, self._k1 - self._k0
        if dt >= d:
            return (self._phi0 + self.gait.period + c * self._k1 * (dt - d), c * self._k1, 0.0)
        x = dt / d
        sx, dsx, _ = _smooth(x)
        phi = self._phi0 + c * (self._k0 * dt + dk * d * (x ** 3 - 0.5 * x ** 4))
        return phi, c * (self._k0 + dk * sx), c * dk * dsx / d

    def _time_of(self, phi: float) -> float:
        """Clock time at which the phase reaches ``phi`` (a boundary at or after the segment)."""
        c = self.scale
        if self._k0 == self._k1:
            return self._t0 + (phi - self._phi0) / (c * self._k0)
        return self._t0 + self._blend + (phi - self._phi0 - self.gait.period) / (c * self._k1)

    # -- the reference ------------------------------------------------------------------------
    def reference(self, t: float, body: Sequence[float] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the joints' reference at clock time ``t``.

        :param body: the measured x, y [m] and heading [rad] in ``odom`` (used at step
            boundaries; None keeps the last targets).
        :return: (angle, rate, acceleration), each shape (n,), rad, rad/s, rad/s².
        """
        phi, w, dw = self._phase(t)
        if self.active and not self._started:
            # Taking over: at the gait's start the first targets apply from its first step (the
            # reference at phi = 0 is still the schedule's); later, from the next boundary.
            self._started = True
            period = self.gait.period
            self._next = 0.0 if phi <= 0.0 else (math.floor(phi / period) + 1.0) * period
        if self._started and self._mark is None and body is not None:
            self._start(t, body)
        if self._t_ref is not None:
            self._psi_ref += self.command[1] * (t - self._t_ref)
            self._t_ref = t
        if self._started and phi >= self._next and t >= self.start_delay:
            while phi >= self._next:
                self._boundary(self._next, body)
                phi = self._phase(t)[0]     # a change of gait starts its phase again
            phi, w, dw = self._phase(t)
        if self._pose is not None:
            # At rest, the pose moving from one gait's mean to the next's over the step.
            x = min(max((phi - self._phi0) / self.gait.period, 0.0), 1.0)
            sx, dsx, ddsx = _smooth(x)
            start, end = self._pose
            period = self.gait.period
            d1 = (end - start) * dsx / period
            return (start + (end - start) * sx, d1 * w,
                    (end - start) * ddsx / (period * period) * (w * w) + d1 * dw)
        theta0, rate0, accel0 = self.gait.reference(phi, self.joints)
        if phi < 0.0:
            return theta0, rate0 * w, accel0 * (w * w)
        x = (phi - self._phi0) / self.gait.period if self._s0 != self._s1 else 1.0
        sx, dsx, ddsx = _smooth(min(max(x, 0.0), 1.0))
        s0, s1 = np.array(self._s0), np.array(self._s1)
        left, right = s0 + (s1 - s0) * sx
        if self._s0 == self._s1 and self._s1 == (1.0, 1.0):
            return theta0, rate0 * w, accel0 * (w * w) + rate0 * dw
        period = self.gait.period
        dl, dr = (s1 - s0) * dsx / period
        ddl, ddr = (s1 - s0) * ddsx / (period * period)
        side = self.side
        s = np.where(side < 0, left, np.where(side > 0, right, 0.5 * (left + right)))
        ds = np.where(side < 0, dl, np.where(side > 0, dr, 0.5 * (dl + dr)))
        dds = np.where(side < 0, ddl, np.where(side > 0, ddr, 0.5 * (ddl + ddr)))
        excursion = theta0 - self.mean
        g = theta0 + (s - 1.0) * excursion
        g1 = s * rate0 + ds * excursion
        g2 = s * accel0 + 2.0 * ds * rate0 + dds * excursion
        return g, g1 * w, g2 * (w * w) + g1 * dw

    @property
    def next_boundary(self) -> float:
        """The phase of the next step boundary (where the targets change next)."""
        return self._next

    def strides(self) -> tuple[float, float]:
        """Return the left and right stride targets of the current step."""
        return self._s1

    @property
    def frequency(self) -> float:
        """The step-frequency target of the current step."""
        return self._k1

    # -- the loops, once per step -------------------------------------------------------------
    def _boundary(self, phi_b: float, body: Sequence[float] | None) -> None:
        t_b = self._time_of(phi_b)
        if self._pose is not None:
            # The rest pose is the new gait's: it starts at its phase zero.
            gait, speed, mean = self._switch
            self.gait, self.mean, self.envelope = gait, mean, self._envelope(speed)
            self.command = self.clamp(*self.command)[0]
            self._pose = self._switch = None
            self._speed_i = self._yaw_i = 0.0
            phi_b = 0.0
        left, right, k = self._targets(t_b, body)
        if self._switch is not None:
            # Changing gait: to rest first (no feedback meanwhile), then the pose.
            if self._s1 == (0.0, 0.0):
                self._pose = (self.mean, self._switch[2])
            left = right = 0.0
            self._speed_i = self._yaw_i = self._difference = 0.0
        k_now = self._k1
        self._t0, self._phi0, self._k0, self._k1 = t_b, phi_b, k_now, k
        # The clock time of one step of phase at the mean of the two frequencies.
        self._blend = self.gait.period / (self.scale * 0.5 * (k_now + k))
        self._s0, self._s1 = self._s1, (left, right)
        self._next = phi_b + self.gait.period

    def _heading(self, psi: float) -> float:
        # Continuous heading from odometry's (−π, π] yaw.
        if self._psi_prev is not None:
            jump = psi - self._psi_prev
            self._psi_turns -= 2.0 * math.pi * round(jump / (2.0 * math.pi))
        self._psi_prev = psi
        return psi + self._psi_turns

    def _start(self, t: float, body: Sequence[float]) -> None:
        # Where the steering takes over: the line of heading hold starts here.
        x, y, psi = float(body[0]), float(body[1]), self._heading(float(body[2]))
        self._mark = (t, x, y, psi)
        self._psi_ref, self._t_ref = psi, t
        self._line = (x, y, psi) if self.command[1] == 0.0 else None

    def _measure(self, t: float, body: Sequence[float] | None) -> tuple[float, float, float]:
        """Read the pose at a boundary; measure the speed and yaw rate since the last one."""
        if body is None:
            return math.nan, math.nan, math.nan
        x, y, psi = float(body[0]), float(body[1]), self._heading(float(body[2]))
        if self._mark is not None and t > self._mark[0]:
            t_m, x_m, y_m, psi_m = self._mark
            dt = t - t_m
            mid = 0.5 * (psi + psi_m)
            self.achieved = (((x - x_m) * math.cos(mid) + (y - y_m) * math.sin(mid)) / dt,
                             (psi - psi_m) / dt)
        self._mark = (t, x, y, psi)
        return x, y, psi

    def _targets(self, t: float, body: Sequence[float] | None) -> tuple[float, float, float]:
        g, (vx, wz) = self.gains, self.command
        v0 = self.envelope.nominal_speed
        x, y, psi = self._measure(t, body)
        if not self.nominal and vx <= 0.0 and wz == 0.0 or v0 <= 0.0:
            # Rest: no feedback (nothing to wind up), strides to zero over the next step.
            self._speed_i = self._yaw_i = 0.0
            self._gain, self._difference, self._line, self._target_w = 0.0, 0.0, None, None
            return 0.0, 0.0, 1.0
        achieved_v, achieved_w = self.achieved
        if self.nominal:
            # No speed command (heading hold alone): the thesis stride and step frequency.
            s, k = 1.0, 1.0
        else:
            top = g.max_stride * g.max_frequency
            if math.isfinite(achieved_v) and self._gain > 0.0:
                self._speed_i += g.speed_integral * (vx - achieved_v) / v0
            self._gain = min(max(vx / v0 + self._speed_i, 0.0), top)
            self._speed_i = self._gain - vx / v0          # no wind-up beyond the limits
            k = min(max(1.0, self._gain / g.max_stride), g.max_frequency)
            s = self._gain / k
        diff = 0.0
        if self.envelope.turning and (self.heading_hold or not self.nominal):
            # Cascade: heading (and sideways offset) -> yaw-rate target -> stride difference,
            # feed-forward through the yaw gain, integral on the yaw rate measured last step.
            target_w = wz
            if self.heading_hold and math.isfinite(psi):
                if self._line is None and wz == 0.0:
                    self._line = (x, y, self._psi_ref)
                target = self._psi_ref
                if self._line is not None:
                    lx, ly, lpsi = self._line
                    offset = -math.sin(lpsi) * (x - lx) + math.cos(lpsi) * (y - ly)
                    target = lpsi - math.atan(g.lateral_gain * offset)
                target_w += g.heading_gain * (target - psi)
            if math.isfinite(achieved_w) and self._target_w is not None:
                self._yaw_i += g.yaw_rate_integral * (self._target_w - achieved_w)
            self._target_w = target_w
            yaw_gain = g.yaw_feedforward * v0 * k / self.half_track   # rad/s per unit of Δ
            # Δ changes by at most difference_rate per step: the yaw per unit of Δ grows
            # steeply as the slower side's stride nears zero, and a faster change would swing
            # the body from side to side.
            wanted = target_w / yaw_gain + self._yaw_i
            room = min(g.max_difference, 0.5 * (g.max_stride - g.min_stride))
            diff = min(max(wanted, self._difference - g.difference_rate, -room),
                       self._difference + g.difference_rate, room)
            self._yaw_i += diff - wanted              # the integral holds what was applied
            # Heading before speed: the stride gives way so that both sides keep their range.
            s = min(max(s, g.min_stride + abs(diff)), g.max_stride - abs(diff))
        self._difference = diff
        return s - diff, s + diff, k

    def status(self) -> dict[str, float]:
        """Return what the steering does: command, targets, the speed achieved last step."""
        left, right = self._s1
        return {'vx_cmd': self.command[0], 'wz_cmd': self.command[1],
                'vx_achieved': self.achieved[0], 'wz_achieved': self.achieved[1],
                'stride_left': left, 'stride_right': right, 'frequency': self._k1,
                'heading_hold': float(self.heading_hold)}
