"""
Tests of the joint servo: actuator law, control law, configuration and closed loop.

The test plant is a rigid actuator plus inertia per joint (the rotor-link coupling of the
simulator is stiff enough to be rigid at the servo's frequencies), with the knee spring and an
optional load torque. With the current held between samples the plant is linear, so it is
discretised exactly (matrix exponential) on a grid ten times finer than the 2 ms control period,
and that discretisation is checked once against scipy's solve_ivp.
"""

import copy
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
import yaml

from quad_gait.config import config_path
from quad_gait.gaits import load_gaits, load_models, split_joint
from quad_gait.servo import Actuator, JointServo, load_servo, ServoGains

CONTROL_PERIOD = 0.002   # s, the gait nodes' servo rate (500 Hz)
SUBSTEPS = 10
QUAD_LEGS = ('front_left', 'front_right', 'rear_left', 'rear_right')
QUAD_JOINTS = [f'{leg}_link{k}' for leg in QUAD_LEGS for k in (1, 2)]
LEG_JOINTS = ['leg_link1', 'leg_link2']


class Plant:
    """
    Rigid actuator + inertia per joint: J w' = tau(i, w) + K (theta) + load.

    :param servo: its actuators and springs define the plant (so the servo's model is exact,
        unless ``inertia_scale`` makes the plant heavier or lighter than the servo believes).
    """

    def __init__(self, servo: JointServo, inertia_scale: float = 1.0) -> None:
        n = servo.n_joints
        self.n = n
        inertia = servo.inertia * inertia_scale
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = servo.spring_torque(np.eye(n)) / inertia[:, None]
        a[n:, n:] = np.diag(-servo.mu ** 2 / servo.r_total / inertia)
        b = np.zeros((2 * n, 2 * n))   # inputs: currents, then load torques
        b[n:, :n] = np.diag(servo.mu * servo.r_shunt / servo.r_total / inertia)
        b[n:, n:] = np.diag(1.0 / inertia)
        self.a, self.b = a, b

    def rhs(self, x, u):
        return self.a @ x + self.b @ u

    def discrete(self, dt: float):
        m = 2 * self.n
        block = np.zeros((2 * m, 2 * m))
        block[:m, :m] = self.a
        block[:m, m:] = self.b
        e = expm(block * dt)
        return e[:m, :m], e[:m, m:]


def run(servo, gait, joints, duration, delay=False, load=None, load_from=2.0):
    """
    Simulate the sampled loop; return times, angle errors (theta - ref) and currents.

    :param delay: apply each current one control period late (DDS).
    :param load: load torque per joint, N m, applied from ``load_from`` on.
    """
    plant = Plant(servo)
    ad, bd = plant.discrete(CONTROL_PERIOD / SUBSTEPS)
    n = servo.n_joints
    x = np.zeros(2 * n)
    x[:n] = gait.reference(0.0, joints)[0]
    pending = np.zeros(n)
    times, errors, currents = [], [], []
    for k in range(int(round(duration / CONTROL_PERIOD))):
        t = k * CONTROL_PERIOD
        command = servo.currents(x[:n], x[n:], *gait.reference(t, joints))
        applied, pending = (pending, command) if delay else (command, command)
        currents.append(command)
        torque = load if (load is not None and t >= load_from) else np.zeros(n)
        u = np.concatenate([applied, torque])
        for s in range(1, SUBSTEPS + 1):
            x = ad @ x + bd @ u
            ts = t + s * CONTROL_PERIOD / SUBSTEPS
            times.append(ts)
            errors.append(x[:n] - gait.reference(ts, joints)[0])
    return np.array(times), np.array(errors), np.array(currents)


def closed_loop_radius(servo, delay, inertia_scale=1.0):
    """Spectral radius of the sampled closed loop, from the servo's own (affine) law."""
    n = servo.n_joints
    ad, bd = Plant(servo, inertia_scale).discrete(CONTROL_PERIOD)
    bi = bd[:, :n]
    gain = np.zeros((n, 2 * n))
    zero = np.zeros(n)
    for c in range(2 * n):
        x = np.zeros(2 * n)
        x[c] = 1e-6   # small enough that no current is clipped
        gain[:, c] = servo.currents(x[:n], x[n:], zero, zero, zero) / 1e-6
    if delay:
        loop = np.block([[ad, bi], [gain, np.zeros((n, n))]])
    else:
        loop = ad + bi @ gain
    return max(abs(np.linalg.eigvals(loop)))


@pytest.fixture(scope='module')
def gaits():
    return load_gaits()


# --- the actuator law and the control law -------------------------------------------------

def test_actuator_constants():
    a = Actuator(mu=0.7, r_m=0.1, r_shunt=0.1, inertia=6.0)
    assert a.current_gain == pytest.approx(0.35)
    assert a.back_emf_damping == pytest.approx(2.45)


@pytest.mark.parametrize('field', ['mu', 'r_m', 'r_shunt', 'inertia'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, math.inf])
def test_actuator_rejects_bad_constants(field, value):
    kwargs = {'mu': 0.7, 'r_m': 0.1, 'r_shunt': 0.1, 'inertia': 6.0, field: value}
    with pytest.raises(ValueError, match=f'Actuator.{field}'):
        Actuator(**kwargs)


@pytest.mark.parametrize('kwargs, field', [
    ({'natural_frequency': 0.0, 'damping_ratio': 0.7}, 'natural_frequency'),
    ({'natural_frequency': math.nan, 'damping_ratio': 0.7}, 'natural_frequency'),
    ({'natural_frequency': math.inf, 'damping_ratio': 0.7}, 'natural_frequency'),
    ({'natural_frequency': 100.0, 'damping_ratio': -0.7}, 'damping_ratio'),
    ({'natural_frequency': 100.0, 'damping_ratio': 0.7, 'current_limit': 0.0},
     'current_limit'),
    ({'natural_frequency': 100.0, 'damping_ratio': 0.7, 'feedforward': 1}, 'feedforward'),
    ({'natural_frequency': True, 'damping_ratio': 0.7}, 'natural_frequency'),
])
def test_gains_reject_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=f'ServoGains.{field}'):
        ServoGains(**kwargs)


def _servo(feedforward=True, limit=math.inf):
    actuators = [Actuator(2.1, 0.1, 0.1, 6.0), Actuator(0.64, 0.1, 0.1, 3.0)]
    return JointServo(actuators, ServoGains(100.0, 0.8, feedforward, limit), [(0, 1, 10.0)])


def test_gains_scale_with_inertia():
    servo = _servo()
    np.testing.assert_allclose(servo.kp, [6.0e4, 3.0e4])
    np.testing.assert_allclose(servo.kd, [2 * 0.8 * 6.0 * 100.0, 2 * 0.8 * 3.0 * 100.0])


def test_torque_is_the_actuator_law():
    servo = _servo()
    i_m, omega = np.array([100.0, -40.0]), np.array([1.5, -3.0])
    expected = [2.1 * (0.1 * 100.0 - 2.1 * 1.5) / 0.2, 0.64 * (0.1 * -40.0 + 0.64 * 3.0) / 0.2]
    np.testing.assert_allclose(servo.torque(i_m, omega), expected)


def test_spring_torque_signs():
    # +K1 (theta2 - theta1) on link1, -K1 (theta2 - theta1) on link2.
    np.testing.assert_allclose(_servo().spring_torque([0.1, 0.4]), [3.0, -3.0])


def test_feedforward_alone_delivers_the_reference_acceleration():
    # On the reference (no error), motor torque + spring torque must equal J theta_ref''.
    servo = _servo()
    theta, omega, accel = np.array([0.2, -0.3]), np.array([2.0, -5.0]), np.array([30.0, -80.0])
    i_m = servo.currents(theta, omega, theta, omega, accel)
    total = servo.torque(i_m, omega) + servo.spring_torque(theta)
    np.testing.assert_allclose(total, servo.inertia * accel, rtol=1e-12, atol=1e-9)


def test_feedback_is_pd_through_the_current_gain():
    servo = _servo(feedforward=False)
    e, e_dot = np.array([0.01, -0.02]), np.array([0.5, 0.1])
    zero = np.zeros(2)
    i_m = servo.currents(zero, zero, e, e_dot, np.array([50.0, 50.0]))
    np.testing.assert_allclose(servo.torque(i_m, zero), servo.kp * e + servo.kd * e_dot)


def test_currents_are_clipped():
    servo = _servo(limit=500.0)
    zero = np.zeros(2)
    i_m = servo.currents(zero, zero, np.array([1.0, -1.0]), zero, zero)
    np.testing.assert_array_equal(i_m, [500.0, -500.0])


@pytest.mark.parametrize('index, name', [(0, 'theta'), (1, 'omega'), (2, 'ref_theta'),
                                         (3, 'ref_rate'), (4, 'ref_accel')])
@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_currents_reject_non_finite_input(index, name, bad):
    args = [np.zeros(2) for _ in range(5)]
    args[index] = np.array([0.0, bad])
    with pytest.raises(ValueError, match=f'{name} is not finite'):
        _servo().currents(*args)


def test_currents_reject_wrong_shape():
    args = [np.zeros(2) for _ in range(5)]
    args[2] = np.zeros(3)
    with pytest.raises(ValueError, match=r'ref_theta must have shape \(2,\)'):
        _servo().currents(*args)


@pytest.mark.parametrize('springs, match', [
    ([(0, 0, 10.0)], 'distinct'),
    ([(0, 2, 10.0)], 'distinct'),
    ([(0, 1, -1.0)], 'stiffness'),
    ([(0, 1, math.nan)], 'stiffness'),
])
def test_servo_rejects_bad_springs(springs, match):
    actuators = [Actuator(1.0, 0.1, 0.1, 6.0)] * 2
    with pytest.raises(ValueError, match=match):
        JointServo(actuators, ServoGains(100.0, 0.7), springs)
    with pytest.raises(ValueError, match='no actuators'):
        JointServo([], ServoGains(100.0, 0.7))


# --- configuration ------------------------------------------------------------------------

@pytest.mark.parametrize('model, joints, mus', [
    ('leg', LEG_JOINTS, [0.7, 1.95]),
    ('biped_single', ['front_link', 'rear_link'], [0.7, 0.64]),
    ('biped', ['front_link1', 'front_link2', 'rear_link1', 'rear_link2'], [2.1, 0.7, 1.95, 0.64]),
    ('quad', QUAD_JOINTS, [2.1, 0.7, 2.1, 0.7, 1.95, 0.64, 1.95, 0.64]),
    ('quad3d', QUAD_JOINTS, [1.95, 0.64, 1.95, 0.64, 2.1, 0.7, 2.1, 0.7]),
    ('quad3d_held', QUAD_JOINTS, [1.95, 0.64, 1.95, 0.64, 2.1, 0.7, 2.1, 0.7]),
])
def test_load_servo_uses_thesis_tables(model, joints, mus):
    servo = load_servo(model, joints)
    np.testing.assert_allclose(servo.mu, mus)
    np.testing.assert_allclose(servo.r_shunt, 0.1)   # 1 / C_m, C_m = 10 F
    spatial = model.startswith('quad3d')
    r_m = 0.2 if spatial else 0.1
    np.testing.assert_allclose(servo.r_total, 0.1 + r_m)
    # I_m 1 + I_w: 5 (Table 3.3), 0.2 (the leg's I_yy of Table 4.6)
    np.testing.assert_allclose(servo.inertia, 1.2 if spatial else 6.0)
    pairs = [(i, j) for i, j, _ in servo.springs]
    if model == 'biped_single':
        assert pairs == []
    else:
        assert pairs == [(2 * k, 2 * k + 1) for k in range(len(joints) // 2)]
        assert all(k1 == 10.0 for _, _, k1 in servo.springs)
    assert servo.gains.current_limit == 40000.0


def test_load_servo_follows_joint_order():
    servo = load_servo('biped', ['rear_link2', 'front_link1', 'rear_link1'])
    np.testing.assert_allclose(servo.mu, [0.64, 2.1, 1.95])
    assert servo.springs == ((2, 0, 10.0),)


@pytest.mark.parametrize('model, joints, match', [
    ('hexapod', LEG_JOINTS, "unknown model 'hexapod'"),
    ('leg', ['leg_link1', 'leg_link3'], "no joint 'leg_link3'"),
    ('leg', ['leg_link1', 'leg_link1'], 'repeated joint'),
    ('leg', [], 'no joints'),
])
def test_load_servo_rejects_bad_requests(model, joints, match):
    with pytest.raises(ValueError, match=match):
        load_servo(model, joints)


def _servo_data():
    with open(config_path('servo.yaml'), encoding='utf-8') as f:
        return yaml.safe_load(f)


@pytest.mark.parametrize('mutate, key', [
    (lambda d: d.pop('gains'), 'gains'),
    (lambda d: d['gains'].pop('natural_frequency'), 'gains.natural_frequency'),
    (lambda d: d['gains'].update(natural_frequency=-5.0), 'gains.natural_frequency'),
    (lambda d: d['gains'].update(damping_ratio='high'), 'gains.damping_ratio'),
    (lambda d: d['gains'].update(feedforward='yes please'), 'gains.feedforward'),
    (lambda d: d['gains'].update(integral=1.0), 'gains.integral'),
    (lambda d: d['models']['leg'].pop('r_m'), 'models.leg.r_m'),
    (lambda d: d['models']['leg'].update(c_m=0.0), 'models.leg.c_m'),
    (lambda d: d['models']['leg'].update(i_w=float('nan')), 'models.leg.i_w'),
    (lambda d: d['models']['leg'].update(k1=-1.0), 'models.leg.k1'),
    (lambda d: d['models']['leg']['mu'].update(leg_link2='strong'), 'models.leg.mu.leg_link2'),
    (lambda d: d['models']['leg'].update(mu=[0.7, 1.95]), 'models.leg.mu'),
    (lambda d: d['models']['leg'].update(gains={'natural_frequency': 0.0}),
     'models.leg.gains.natural_frequency'),
    (lambda d: d['models']['leg'].update(kp=1e5), 'models.leg.kp'),
    (lambda d: d.update(models=[]), 'models'),
])
def test_bad_servo_file_names_file_and_key(tmp_path, mutate, key):
    data = copy.deepcopy(_servo_data())
    mutate(data)
    path = tmp_path / 'servo.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError) as info:
        load_servo('leg', LEG_JOINTS, path)
    message = str(info.value)
    assert str(path) in message and f"'{key}'" in message, message


def test_model_gains_override_defaults(tmp_path):
    data = _servo_data()
    data['models']['leg']['gains'] = {'natural_frequency': 50.0}
    path = tmp_path / 'servo.yaml'
    path.write_text(yaml.safe_dump(data))
    servo = load_servo('leg', LEG_JOINTS, path)
    np.testing.assert_allclose(servo.kp, 6.0 * 50.0 ** 2)
    assert servo.gains.damping_ratio == data['gains']['damping_ratio']


# --- closed loop on the test plant --------------------------------------------------------

def test_plant_discretisation_matches_solve_ivp():
    servo = load_servo('leg', LEG_JOINTS)
    plant = Plant(servo)
    ad, bd = plant.discrete(CONTROL_PERIOD)
    rng = np.random.default_rng(3)
    x = np.array([0.1, 0.2, 0.5, -1.0])
    for _ in range(20):
        u = np.concatenate([rng.uniform(-3000.0, 3000.0, 2), rng.uniform(-500.0, 500.0, 2)])
        exact = solve_ivp(lambda t, y: plant.rhs(y, u), (0.0, CONTROL_PERIOD), x,
                          method='DOP853', rtol=1e-12, atol=1e-12).y[:, -1]
        x_next = ad @ x + bd @ u
        np.testing.assert_allclose(x_next, exact, rtol=1e-9, atol=1e-11)
        x = x_next


@pytest.mark.parametrize('delay', [False, True], ids=['no-delay', 'one-period-delay'])
@pytest.mark.parametrize('model, gait_name, joints', [
    ('leg', 'swing', LEG_JOINTS),
    ('quad', 'trot', QUAD_JOINTS),
])
def test_free_swing_tracks_schedules(gaits, delay, model, gait_name, joints):
    servo = load_servo(model, joints)
    gait = gaits[gait_name]
    _, errors, currents = run(servo, gait, joints, 10.0, delay=delay)
    rms = np.sqrt(np.mean(errors ** 2, axis=0))
    first_step = [j for j, joint in enumerate(joints) if gait.pattern_names(
        joint.rsplit('_link', 1)[0])[0] == 'first_step']
    assert np.all(rms[first_step] < 0.01), rms
    # Second-step Link2 (SF4) reverses by 17 rad/s at every step boundary, which the limited
    # current cannot follow instantly; it still stays within 0.015 rad RMS.
    assert np.all(rms < 0.015), rms
    # The errors do not grow: the last second is no worse than the second one.
    seconds = np.array_split(errors, 10)
    assert np.all(np.abs(seconds[-1]).max(axis=0) <= 1.05 * np.abs(seconds[1]).max(axis=0))
    assert np.all(np.abs(currents) <= servo.gains.current_limit)


def test_feedforward_matters(gaits):
    # Away from the step-boundary kinks (which no servo follows instantly) the model terms
    # leave almost nothing for the feedback to do.
    servo = load_servo('leg', LEG_JOINTS)
    plain = JointServo(servo.actuators, ServoGains(
        servo.gains.natural_frequency, servo.gains.damping_ratio, False,
        servo.gains.current_limit), servo.springs)
    rms = []
    for s in (servo, plain):
        times, errors, _ = run(s, gaits['swing'], LEG_JOINTS, 3.0, delay=True)
        smooth = (times % 1.0) > 0.1
        rms.append(np.sqrt(np.mean(errors[smooth] ** 2, axis=0)))
    assert np.all(rms[0] < 1e-4), rms
    assert np.all(rms[1] > 20.0 * rms[0]), rms


@pytest.mark.parametrize('delay', [False, True], ids=['no-delay', 'one-period-delay'])
def test_step_load_gives_bounded_deflection(gaits, delay):
    # A stance-like load: 1000 N m on both links from t = 2 s.
    servo = load_servo('leg', LEG_JOINTS)
    load = np.array([1000.0, 1000.0])
    times, errors, _ = run(servo, gaits['swing'], LEG_JOINTS, 6.0, delay=delay, load=load)
    loaded = errors[times >= 2.0]
    assert np.all(np.sqrt(np.mean(loaded ** 2, axis=0)) < 0.02)
    assert np.all(np.abs(loaded).max(axis=0) < 0.03)
    # The PD's static deflection is load / kp; the tracking errors average out around it.
    np.testing.assert_allclose(loaded.mean(axis=0), load / servo.kp, rtol=0.2)
    first, *_, last = np.array_split(errors[times >= 3.0], 3)
    assert np.all(np.abs(last).max(axis=0) <= 1.05 * np.abs(first).max(axis=0))


@pytest.mark.parametrize('delay', [False, True], ids=['no-delay', 'one-period-delay'])
@pytest.mark.parametrize('inertia_scale', [0.5, 1.0, 10.0, 100.0])
def test_sampled_loop_is_stable(delay, inertia_scale):
    # Plant lighter (loop gain doubled) or much heavier (a planted foot couples the link to
    # the body) than the servo's model.
    servo = load_servo('quad', QUAD_JOINTS)
    assert closed_loop_radius(servo, delay, inertia_scale) < 1.0


def test_stability_check_can_fail():
    # The same check flags a servo too fast for the delayed loop.
    servo = load_servo('leg', LEG_JOINTS)
    fast = JointServo(servo.actuators, ServoGains(400.0, 0.7), servo.springs)
    assert closed_loop_radius(fast, delay=False) < 1.0
    assert closed_loop_radius(fast, delay=True) > 1.0
    _, errors, _ = run(fast, load_gaits()['swing'], LEG_JOINTS, 0.5, delay=True)
    assert np.abs(errors[-100:]).max() > 1.0 or not np.all(np.isfinite(errors))


def test_servo_data_covers_exactly_the_model_table():
    # A model added to the table (quad_gait config/gaits.yaml) needs its servo data, and the
    # other way round; every joint belongs to a leg of the model and every leg has a joint.
    table = load_models()
    models = _servo_data()['models']
    assert list(models) == list(table)
    for model, entry in table.items():
        legs = [split_joint(joint)[0] for joint in models[model]['mu']]
        assert set(legs) == set(entry.legs), model
