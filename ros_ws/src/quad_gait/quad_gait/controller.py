"""
The gait controller: the servo loop of the offline runner and of the gait node.

At each control instant it evaluates the gait's joint-angle reference at that time and turns
the measured joint states into the motor currents of the joint servo (quad_gait.servo) that
track it. Pure: no ROS, so the runner's loop and the node's answers are the same arithmetic.
"""

from typing import Callable, Sequence

import numpy as np

from quad_gait.gaits import Gait
from quad_gait.servo import JointServo, load_servo, ServoGains
from quad_gait.steering import Steering

ServoFor = Callable[[tuple[str, ...]], JointServo]


class GaitController:
    """
    Schedule reference at a time, then servo currents, for one gait.

    :param gait: the gait.
    :param servo_for: builds the servo for a tuple of joint names (called once per order).
    :param step_period: duration of one step, s (the schedules are stretched to it); None
        keeps the gait's own period.
    :param start_delay: the gait's t = 0 is at this time, s.
    :param joints: the joint order of every call, if known now (else call :meth:`prepare`).
    """

    def __init__(self, gait: Gait, servo_for: ServoFor, step_period: float | None = None,
                 start_delay: float = 0.0, joints: Sequence[str] | None = None) -> None:
        self.gait = gait
        self._servo_for = servo_for
        # Time scale: the schedule's own time runs at T0/T of the clock.
        self.scale = gait.period / (gait.period if step_period is None else step_period)
        self.start_delay = float(start_delay)
        self.joints: tuple[str, ...] = ()
        self.servo: JointServo | None = None
        # The closed-loop layer (quad_gait.steering), once the caller attaches one; inactive,
        # the references are the open-loop schedule's, bit for bit.
        self.steering: Steering | None = None
        if joints is not None:
            self.prepare(joints)

    def prepare(self, joints: Sequence[str]) -> None:
        """
        Build the servo for ``joints`` (e.g. the order of the joint_states names).

        :param joints: joint names, in the order of every later call.
        :raises ValueError: a joint unknown to the servo model or to the gait.
        """
        joints = tuple(joints)
        servo = self._servo_for(joints)
        self.gait.reference(0.0, joints)
        self.joints, self.servo = joints, servo

    def steer(self, nominal_speed: float, half_track: float, gains=None) -> Steering:
        """
        Attach the closed-loop layer (inactive until commanded) for the prepared joints.

        :param nominal_speed: the gait's no-slip speed, m/s
            (:func:`~quad_gait.steering.no_slip_speed`).
        :param half_track: half the distance between left and right feet, m.
        :param gains: :class:`~quad_gait.steering.SteeringGains` (default config/steering.yaml).
        """
        from quad_gait.steering import load_steering_gains
        self.steering = Steering(self.gait, self.joints, nominal_speed, half_track,
                                 gains or load_steering_gains(), self.scale, self.start_delay)
        return self.steering

    def reference(self, t: float, body: Sequence[float] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the reference at time ``t``.

        :param t: time, s (the simulation clock).
        :param body: measured x, y, heading in ``odom`` (for the steering; None: none).
        :return: (angle, rate, acceleration), each shape (n,), in rad, rad/s and rad/s^2.
        """
        if self.steering is not None and self.steering.active:
            return self.steering.reference(t, body)
        k = self.scale
        theta, rate, accel = self.gait.reference((t - self.start_delay) * k, self.joints)
        return theta, rate * k, accel * (k * k)

    def command(self, t: float, theta: np.ndarray, omega: np.ndarray,
                body: Sequence[float] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the reference at ``t`` and the currents that track it.

        :param t: time, s.
        :param theta: measured joint angles, rad, in the prepared joint order.
        :param omega: measured joint rates, rad/s.
        :param body: measured x, y, heading in ``odom`` (for the steering).
        :return: (reference angles, reference rates, currents in A), each shape (n,).
        """
        ref = self.reference(t, body)
        return ref[0], ref[1], self.servo.currents(theta, omega, *ref)


def servo_builder(model: str, servo_file: str | None = None, natural_frequency: float = 0.0,
                  damping_ratio: float = 0.0, current_limit: float = 0.0) -> ServoFor:
    """
    Return a function joints -> the model's JointServo, gains replaced where the values are > 0.

    :param model: model id of servo.yaml.
    :param servo_file: the servo YAML file; None the package's.
    :param natural_frequency: replaces the file's natural frequency, rad/s (0: the file's).
    :param damping_ratio: replaces the file's damping ratio (0: the file's).
    :param current_limit: replaces the file's current limit, A (0: the file's).
    :return: the builder.
    """
    def build(joints: tuple[str, ...]) -> JointServo:
        servo = load_servo(model, joints, servo_file)
        if not (natural_frequency or damping_ratio or current_limit):
            return servo
        g = servo.gains
        gains = ServoGains(natural_frequency=natural_frequency or g.natural_frequency,
                           damping_ratio=damping_ratio or g.damping_ratio,
                           feedforward=g.feedforward,
                           current_limit=current_limit or g.current_limit)
        return JointServo(servo.actuators, gains, servo.springs)
    return build
