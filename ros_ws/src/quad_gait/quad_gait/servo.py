"""
The joint servo: motor currents that make every link track its joint-angle reference.

The thesis feeds its schedules to the motors as "power supply"; a current source driving an
inertia cannot hold an angle by itself, so the project turns the schedules into joint-angle
references and closes a loop per joint (MODEL.md section 5, Decision).

Plant per joint, as the servo models it (MODEL.md section 3): a current source i_m feeds a shunt
resistance R_sh = 1/C_m in parallel with R_m in series with a gyrator of modulus mu, so the motor
torque is

    tau = mu (R_sh i_m - mu omega) / (R_sh + R_m),

omega the rotor speed, which the very stiff rotor-link coupling makes equal to the link's
angular velocity. The link (rotor plus link inertia J) also feels the knee spring
K_1 (theta2 - theta1): +K_1 (theta2 - theta1) on link1 and -K_1 (theta2 - theta1) on link2, and
unknown ground loads.

Control law, per joint: a computed-torque PD with feedforward,

    tau_d = J theta_ref'' + kp e + kd e' - (spring torque from the measured angles),
    kp = J omega_n^2,  kd = 2 zeta J omega_n,  e = theta_ref - theta,

inverted through the actuator law (which adds the back-EMF term) into i_m, clipped to
+-current_limit. Gains are set by a natural frequency and a damping ratio, so one setting gives
every joint the same closed-loop dynamics whatever its inertia.
"""

from collections.abc import Sequence
from dataclasses import dataclass
import math
import pathlib

import numpy as np

from quad_gait.config import as_float, check_keys, config_path, data_error, load_yaml
from quad_gait.gaits import split_joint

SERVO_FILE = 'servo.yaml'


@dataclass(frozen=True)
class Actuator:
    """
    One joint's motor and link, as the servo models them.

    :param mu: gyrator modulus (torque constant), N m/A.
    :param r_m: armature resistance, Ohm.
    :param r_shunt: shunt resistance across the current source, Ohm (1/C_m in the thesis).
    :param inertia: rotor plus link inertia, kg m^2.
    """

    mu: float
    r_m: float
    r_shunt: float
    inertia: float

    def __post_init__(self) -> None:
        for name in ('mu', 'r_m', 'r_shunt', 'inertia'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f'Actuator.{name}: must be a positive finite number, '
                                 f'got {value!r}')

    @property
    def current_gain(self) -> float:
        """Torque per unit source current at rest, mu R_sh / (R_sh + R_m), N m/A."""
        return self.mu * self.r_shunt / (self.r_shunt + self.r_m)

    @property
    def back_emf_damping(self) -> float:
        """Torque per unit speed at zero current, mu^2 / (R_sh + R_m), N m s/rad."""
        return self.mu * self.mu / (self.r_shunt + self.r_m)


@dataclass(frozen=True)
class ServoGains:
    """
    Servo settings shared by all joints.

    :param natural_frequency: closed-loop natural frequency omega_n, rad/s.
    :param damping_ratio: closed-loop damping ratio zeta.
    :param feedforward: add the model terms (J theta_ref'', back-EMF and knee-spring
        compensation); off leaves a plain PD through the actuator's current gain.
    :param current_limit: magnitude limit of every commanded current, A.
    """

    natural_frequency: float
    damping_ratio: float
    feedforward: bool = True
    current_limit: float = math.inf

    def __post_init__(self) -> None:
        checks = (('natural_frequency', self.natural_frequency, False),
                  ('damping_ratio', self.damping_ratio, False),
                  ('current_limit', self.current_limit, True))
        for name, value, may_be_inf in checks:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    value > 0.0 and (math.isfinite(value) or may_be_inf)):
                raise ValueError(f'ServoGains.{name}: must be a positive number, got {value!r}')
        if not isinstance(self.feedforward, bool):
            raise ValueError(f'ServoGains.feedforward: must be true or false, '
                             f'got {self.feedforward!r}')


class JointServo:
    """
    Computed-torque PD servo for n joints, returning motor source currents.

    :param actuators: one per joint, in the joint order of every call.
    :param gains: the shared settings.
    :param springs: knee springs as (i, j, k1): joint i is the leg's link1, joint j its link2,
        k1 the stiffness in N m/rad.
    """

    def __init__(self, actuators: Sequence[Actuator], gains: ServoGains,
                 springs: Sequence[tuple[int, int, float]] = ()) -> None:
        self.actuators = tuple(actuators)
        if not self.actuators:
            raise ValueError('JointServo: no actuators')
        self.gains = gains
        n = len(self.actuators)
        self.springs = tuple((int(i), int(j), float(k)) for i, j, k in springs)
        for i, j, k in self.springs:
            if not (0 <= i < n and 0 <= j < n and i != j):
                raise ValueError(f'JointServo.springs: ({i}, {j}) is not a pair of distinct '
                                 f'joints among {n}')
            if not (math.isfinite(k) and k >= 0.0):
                raise ValueError(f'JointServo.springs: stiffness of ({i}, {j}) must be finite '
                                 f'and not negative, got {k!r}')
        self.inertia = np.array([a.inertia for a in self.actuators])
        self.mu = np.array([a.mu for a in self.actuators])
        self.r_shunt = np.array([a.r_shunt for a in self.actuators])
        self.r_total = np.array([a.r_shunt + a.r_m for a in self.actuators])
        w_n = gains.natural_frequency
        self.kp = self.inertia * w_n * w_n
        self.kd = 2.0 * gains.damping_ratio * self.inertia * w_n
        # The spring torque on every joint is a linear map of the angles: tau_s = S theta.
        self._spring_matrix = np.zeros((n, n))
        for i, j, k in self.springs:
            self._spring_matrix[i, j] += k
            self._spring_matrix[i, i] -= k
            self._spring_matrix[j, i] += k
            self._spring_matrix[j, j] -= k
        for array in (self.inertia, self.mu, self.r_shunt, self.r_total, self.kp, self.kd,
                      self._spring_matrix):
            array.flags.writeable = False

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.actuators)

    def torque(self, i_m: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """
        Motor torque of each joint: the actuator law mu (R_sh i_m - mu omega) / (R_sh + R_m).

        :param i_m: source currents, A, shape (n,).
        :param omega: rotor speeds, rad/s, shape (n,).
        :return: torques, N m, shape (n,).
        """
        i_m = np.asarray(i_m, dtype=float)
        omega = np.asarray(omega, dtype=float)
        return self.mu * (self.r_shunt * i_m - self.mu * omega) / self.r_total

    def spring_torque(self, theta: np.ndarray) -> np.ndarray:
        """
        Knee-spring torque on each joint at the angles ``theta``.

        :param theta: joint angles, rad, shape (n,).
        :return: torques, N m, shape (n,).
        """
        return self._spring_matrix @ np.asarray(theta, dtype=float)

    def currents(self, theta: np.ndarray, omega: np.ndarray, ref_theta: np.ndarray,
                 ref_rate: np.ndarray, ref_accel: np.ndarray) -> np.ndarray:
        """
        Source currents that drive the joints towards the reference.

        :param theta: measured angles, rad, shape (n,).
        :param omega: measured angular velocities, rad/s, shape (n,).
        :param ref_theta: reference angles, rad, shape (n,).
        :param ref_rate: reference rates, rad/s, shape (n,).
        :param ref_accel: reference accelerations, rad/s^2, shape (n,).
        :return: currents, A, shape (n,), each within +-current_limit.
        :raises ValueError: an input of the wrong shape or not finite.
        """
        n = self.n_joints
        arrays = (theta, omega, ref_theta, ref_rate, ref_accel)
        try:
            stacked = np.array(arrays, dtype=float)
        except ValueError:
            stacked = None     # ragged: the loop below names the input
        # One check of all five on the 1 kHz path; the loop only runs to name a bad input.
        if stacked is None or stacked.shape != (5, n) or not np.isfinite(stacked).all():
            for name, value in zip(('theta', 'omega', 'ref_theta', 'ref_rate', 'ref_accel'),
                                   arrays):
                a = np.asarray(value, dtype=float)
                if a.shape != (n,):
                    raise ValueError(f'JointServo.currents: {name} must have shape ({n},), '
                                     f'got {a.shape}')
                if not np.all(np.isfinite(a)):
                    raise ValueError(f'JointServo.currents: {name} is not finite: {a.tolist()}')
        theta, omega, ref_theta, ref_rate, ref_accel = stacked
        tau = self.kp * (ref_theta - theta) + self.kd * (ref_rate - omega)
        if self.gains.feedforward:
            tau += self.inertia * ref_accel - self._spring_matrix @ theta
            # Invert tau = mu (R_sh i - mu omega) / (R_sh + R_m) for i, back-EMF included.
            i_m = (tau * self.r_total / self.mu + self.mu * omega) / self.r_shunt
        else:
            i_m = tau * self.r_total / (self.mu * self.r_shunt)
        limit = self.gains.current_limit
        return np.clip(i_m, -limit, limit)


def load_servo(model: str, joint_names: Sequence[str],
               path: str | pathlib.Path | None = None) -> JointServo:
    """
    Build the servo of a model's joints from the servo configuration.

    :param model: model id (``leg``, ``biped_single``, ``biped``, ``quad``, ...).
    :param joint_names: the joints, in the order of every later call.
    :param path: the YAML file; default the package's config/servo.yaml.
    :return: the servo; a knee spring links ``<leg>_link1`` and ``<leg>_link2`` when both are
        among the joints.
    :raises ValueError: unknown model or joint, or a bad file (naming the file and key).
    """
    path = pathlib.Path(path) if path is not None else config_path(SERVO_FILE)
    data = check_keys(load_yaml(path), path, '', ('gains', 'models'))
    gains = _gains(data['gains'], path, 'gains', {})
    models = data['models']
    if not isinstance(models, dict) or not models:
        raise data_error(path, 'models', 'expected a mapping model id -> actuator constants')
    if model not in models:
        raise ValueError(f'{path}: unknown model {model!r} (known: {", ".join(map(str, models))})')
    key = f'models.{model}'
    entry = check_keys(models[model], path, key, ('r_m', 'c_m', 'i_m', 'i_w', 'mu'),
                       ('k1', 'source', 'gains'))
    if 'gains' in entry:
        # A model may override some of the default gains (e.g. a lighter link).
        defaults = {'natural_frequency': gains.natural_frequency,
                    'damping_ratio': gains.damping_ratio,
                    'feedforward': gains.feedforward, 'current_limit': gains.current_limit}
        gains = _gains(entry['gains'], path, f'{key}.gains', defaults)
    r_m = as_float(entry['r_m'], path, f'{key}.r_m', positive=True)
    c_m = as_float(entry['c_m'], path, f'{key}.c_m', positive=True)
    inertia = (as_float(entry['i_m'], path, f'{key}.i_m', positive=True)
               + as_float(entry['i_w'], path, f'{key}.i_w', positive=True))
    # Single-link legs have no knee, hence no k1.
    k1 = as_float(entry.get('k1', 0.0), path, f'{key}.k1', nonnegative=True)
    mus = entry['mu']
    if not isinstance(mus, dict) or not mus:
        raise data_error(path, f'{key}.mu', 'expected a mapping joint name -> gyrator modulus')
    joint_names = list(joint_names)
    if not joint_names:
        raise ValueError('load_servo: no joints given')
    if len(set(joint_names)) != len(joint_names):
        raise ValueError(f'load_servo: repeated joint names in {joint_names}')
    actuators = []
    for joint in joint_names:
        if joint not in mus:
            raise ValueError(f'{path}: model {model!r} has no joint {joint!r} (its joints: '
                             f'{", ".join(map(str, mus))})')
        mu = as_float(mus[joint], path, f'{key}.mu.{joint}', positive=True)
        actuators.append(Actuator(mu=mu, r_m=r_m, r_shunt=1.0 / c_m, inertia=inertia))
    springs = []
    index = {joint: j for j, joint in enumerate(joint_names)}
    for joint in joint_names:
        leg, _ = split_joint(joint)
        if joint.endswith('_link1') and f'{leg}_link2' in index and k1 > 0.0:
            springs.append((index[joint], index[f'{leg}_link2'], k1))
    return JointServo(actuators, gains, springs)


def _gains(entry: object, path: pathlib.Path, key: str, defaults: dict) -> ServoGains:
    names = ('natural_frequency', 'damping_ratio', 'feedforward', 'current_limit')
    required = tuple(n for n in names if n not in defaults)
    optional = tuple(n for n in names if n in defaults)
    entry = check_keys(entry, path, key, required, optional)
    values = dict(defaults)
    for name in ('natural_frequency', 'damping_ratio', 'current_limit'):
        if name in entry:
            values[name] = as_float(entry[name], path, f'{key}.{name}', positive=True)
    if 'feedforward' in entry:
        if not isinstance(entry['feedforward'], bool):
            raise data_error(path, f'{key}.feedforward', 'expected true or false')
        values['feedforward'] = entry['feedforward']
    return ServoGains(**values)
