"""
The node layers' pure parts, without DDS.

Labelled arrays, the command gate, observations and the run record the simulator keeps,
geometry and messages.
"""

import math
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import nodes_support  # noqa: E402,F401,I100  (puts the packages on sys.path)

from quad_bg_sim.analysis.run_record import load_record, RunRecord, save_record  # noqa: E402,I100
from quad_bg_sim.command_gate import CommandGate, Throttle, Verdict  # noqa: E402
from quad_bg_sim.geometry import hip_height, leg_points, robot_points  # noqa: E402
from quad_bg_sim.messages import (  # noqa: E402
    contact_labels, contact_values, energy_labels, energy_values, joint_state_msg,
    MarkerBuilder, odometry_msg, read_joint_state, StateMessages, yaw_of)
from quad_bg_sim.models import build_model  # noqa: E402
from quad_bg_sim.observation import advance, Observation, StateSampler  # noqa: E402
from quad_bg_sim.plant import Plant, SimulationError  # noqa: E402
from quad_bg_sim.stats import Percentiles  # noqa: E402
from quad_gait.controller import GaitController, servo_builder  # noqa: E402
from quad_gait.gaits import resolve_gait  # noqa: E402
from quad_gait.protocol import (  # noqa: E402
    labelled_array, ns_of_time, parse_stamp_label, read_labelled, stamp, stamp_label, stamp_ns)

LEG = ('leg_link1', 'leg_link2')


# -- labelled arrays and stamps ---------------------------------------------------------------
def test_labelled_array_round_trip_with_stamp():
    msg = labelled_array(LEG, [1.5, -2.0], answers_ns=12_345_000_001)
    assert [d.label for d in msg.layout.dim] == ['leg_link1', 'leg_link2',
                                                 'stamp=12.345000001']
    assert [(d.size, d.stride) for d in msg.layout.dim[:2]] == [(1, 1), (1, 1)]
    labels, data, stamp_text = read_labelled(msg)
    assert labels == LEG and data.tolist() == [1.5, -2.0]
    assert parse_stamp_label(stamp_text) == 12_345_000_001


@pytest.mark.parametrize('label', ['stamp=1.5', 'stamp=x.000000000', 'stamp=1', 'stamp=',
                                   'time=1.000000000', 'stamp=-1.000000000'])
def test_malformed_stamp_labels_are_rejected(label):
    with pytest.raises(ValueError, match='stamp='):
        parse_stamp_label(label)


def test_stamps_are_exact_nanoseconds():
    # 10000 steps of 1 ms do not sum to 10.0 in floating point; the stamp must still be 10 s.
    t = sum([1e-3] * 10000)
    assert t != 10.0
    ns = ns_of_time(t)
    assert ns == 10_000_000_000
    assert stamp_ns(stamp(ns)) == ns
    assert (stamp(ns).sec, stamp(ns).nanosec) == (10, 0)


# -- the command gate -------------------------------------------------------------------------
def gate(**kw):
    g = CommandGate(LEG, current_limit=kw.get('limit', 100.0),
                    watchdog_timeout=kw.get('timeout', 0.2), max_age=kw.get('max_age', 0.02))
    g.published(1_000_000_000)
    return g


def stamp_of(seconds):
    return stamp_label(ns_of_time(seconds))


@pytest.mark.parametrize('labels, values, stamp_text, problem, words', [
    ((), [1.0], None, 'wrong_length', '1 values for 2 joints'),
    ((), [1.0, 2.0, 3.0], None, 'wrong_length', '3 values'),
    (('a', 'b'), [1.0, 2.0], None, 'wrong_labels', "['a', 'b']"),
    (('leg_link2', 'leg_link1'), [1.0, 2.0], None, 'wrong_labels', 'motor order'),
    (LEG, [1.0, 2.0], 'stamp=oops', 'bad_stamp', 'stamp=oops'),
    (LEG, [1.0, 2.0], stamp_of(5.0), 'bad_stamp', 'never published'),
    (LEG, [math.nan, 2.0], None, 'non_finite', 'leg_link1'),
    (LEG, [1.0, math.inf], stamp_of(1.0), 'non_finite', 'leg_link2'),
    (LEG, [1.0, 2.0], stamp_of(0.5), 'stale', '0.500 s older'),
])
def test_bad_commands_are_rejected_and_named(labels, values, stamp_text, problem, words):
    g = gate()
    assert g.offer(LEG, [3.0, 4.0], None, wall=10.0).accepted
    verdict = g.offer(labels, np.array(values), stamp_text, wall=10.01)
    assert not verdict.accepted and verdict.problem == problem
    assert words in verdict.message and '\n' not in verdict.message
    assert g.counts[problem] == 1
    # The good command before it is still held.
    currents, _ = g.held(10.02, 1_000_000_000)
    assert currents.tolist() == [3.0, 4.0]


def test_commands_beyond_the_limit_are_clamped_and_held():
    g = gate(limit=100.0)
    verdict = g.offer(LEG, np.array([250.0, -1e9]), None, wall=1.0)
    assert verdict.accepted and verdict.problem == 'over_limit'
    assert 'leg_link2' in verdict.message and 'clamped' in verdict.message
    currents, _ = g.held(1.0, 1_000_000_000)
    assert currents.tolist() == [100.0, -100.0]


def test_unlabelled_and_fresh_stamped_commands_are_accepted():
    g = gate()
    assert g.offer((), np.array([1.0, 2.0]), None, wall=1.0) == Verdict(True)
    # Answering the latest state or one 20 ms (max_age) older is fresh (the older one first:
    # after the newer one it would be out of order).
    assert g.offer(LEG, np.array([1.0, 2.0]), stamp_of(0.98), wall=1.0).accepted
    assert g.answered_ns() == 980_000_000
    assert g.offer(LEG, np.array([1.0, 2.0]), stamp_of(1.0), wall=1.0).accepted
    assert g.answered_ns() == 1_000_000_000


@pytest.mark.parametrize('wall, sim_s', [(0.21, 1.0), (0.0, 1.21)])
def test_watchdog_trips_once_on_wall_or_sim_time_and_recovers(wall, sim_s):
    g = gate(timeout=0.2)
    g.offer(LEG, np.array([5.0, 6.0]), None, wall=0.0)
    assert g.held(0.1, 1_100_000_000) == (pytest.approx(np.array([5.0, 6.0])), None)
    currents, event = g.held(wall, ns_of_time(sim_s))
    assert currents.tolist() == [0.0, 0.0] and event == 'tripped'
    assert g.held(wall + 0.01, ns_of_time(sim_s)) == (pytest.approx(np.zeros(2)), None)
    assert g.trips == 1 and g.tripped
    g.published(ns_of_time(sim_s))
    g.offer(LEG, np.array([7.0, 8.0]), None, wall=wall + 0.02)
    currents, event = g.held(wall + 0.03, ns_of_time(sim_s))
    assert currents.tolist() == [7.0, 8.0] and event == 'recovered'


def test_no_command_yet_means_zero_currents_without_a_watchdog_event():
    g = gate()
    assert g.held(100.0, 5_000_000_000) == (pytest.approx(np.zeros(2)), None)
    assert not g.has_command


def test_after_a_reset_answers_to_old_states_are_dropped_quietly():
    g = gate()
    g.reset(wall=10.0, latest_ns=0, grace=1.0)
    late = g.offer(LEG, np.array([1.0, 2.0]), stamp_of(0.8), wall=10.1)
    assert late == Verdict(False) and sum(g.counts.values()) == 0
    # After the grace period the same command is a bad stamp.
    assert g.offer(LEG, np.array([1.0, 2.0]), stamp_of(0.8), wall=11.5).problem == 'bad_stamp'


def test_wait_answer_matches_the_stamp():
    g = gate()
    assert not g.wait_answer(1_000_000_000, 0.01)
    g.offer(LEG, np.array([1.0, 2.0]), stamp_of(0.998), wall=0.0)
    assert not g.wait_answer(1_000_000_000, 0.01)
    g.offer(LEG, np.array([1.0, 2.0]), stamp_of(1.0), wall=0.0)
    assert g.wait_answer(1_000_000_000, 0.01)


def test_throttle_allows_one_warning_per_kind_per_period():
    th = Throttle(5.0)
    assert th.ready('stale', 0.0) and th.ready('non_finite', 0.1)
    assert not th.ready('stale', 4.9)
    assert th.ready('stale', 5.0)
    assert th.suppressed == {'stale': 1}


def test_out_of_order_commands_are_rejected_and_the_newer_one_held():
    g = gate()
    assert g.offer(LEG, np.array([1.0, 2.0]), stamp_of(0.998), wall=1.0).accepted
    verdict = g.offer(LEG, np.array([5.0, 6.0]), stamp_of(0.996), wall=1.001)
    assert not verdict.accepted and verdict.problem == 'out_of_order'
    assert '0.996000 s' in verdict.message and '0.998000 s' in verdict.message
    assert '\n' not in verdict.message
    assert g.counts['out_of_order'] == 1 and g.accepted == 1
    assert g.answered_ns() == 998_000_000
    assert g.held(1.002, 1_000_000_000)[0].tolist() == [1.0, 2.0]
    # In lockstep the simulator waits for the answer to its state: the old one is no answer.
    assert g.wait_answer(998_000_000, 0.0)


def test_a_repeated_answer_to_the_same_state_replaces_the_held_one():
    g = gate()
    assert g.offer(LEG, np.array([1.0, 2.0]), stamp_of(1.0), wall=1.0).accepted
    assert g.offer(LEG, np.array([3.0, 4.0]), stamp_of(1.0), wall=1.001) == Verdict(True)
    assert g.held(1.002, 1_000_000_000)[0].tolist() == [3.0, 4.0]
    assert sum(g.counts.values()) == 0


def test_unstamped_commands_are_never_out_of_order():
    g = gate()
    assert g.offer(LEG, np.array([1.0, 2.0]), stamp_of(0.998), wall=1.0).accepted
    assert g.offer((), np.array([3.0, 4.0]), None, wall=1.001).accepted
    # With an unstamped command held there is no order to break.
    assert g.offer(LEG, np.array([5.0, 6.0]), stamp_of(0.990), wall=1.002).accepted
    assert sum(g.counts.values()) == 0


def test_after_a_reset_small_stamps_are_in_order_again():
    g = gate()
    assert g.offer(LEG, np.array([1.0, 2.0]), stamp_of(1.0), wall=1.0).accepted
    g.reset(wall=2.0, latest_ns=0, grace=1.0)
    g.published(2_000_000)
    # Past the grace period, so any rejection would be counted and warned about.
    assert g.offer(LEG, np.array([3.0, 4.0]), stamp_of(0.0), wall=3.5).accepted
    assert g.offer(LEG, np.array([5.0, 6.0]), stamp_of(0.002), wall=3.6).accepted
    assert g.offer(LEG, np.array([7.0, 8.0]), stamp_of(0.0), wall=3.7).problem == 'out_of_order'
    # Within the grace period an older answer is most likely one sent before the reset: quiet.
    g.reset(wall=4.0, latest_ns=0, grace=1.0)
    g.published(2_000_000)
    assert g.offer(LEG, np.array([3.0, 4.0]), stamp_of(0.002), wall=4.1).accepted
    assert g.offer(LEG, np.array([5.0, 6.0]), stamp_of(0.0), wall=4.2) == Verdict(False)
    assert g.counts['out_of_order'] == 1


def test_flood_admits_a_few_commands_per_published_state():
    g = CommandGate(LEG, 100.0, 0.2, 0.02, flood_per_state=4, flood_rate=0.0,
                    flood_burst=10)
    # A burst up to flood_burst passes, then only flood_per_state per state published.
    assert all(g.admit(1.0) for _ in range(10))
    assert not g.admit(1.0) and g.counts['flood'] == 1
    g.published(2_000_000)
    assert [g.admit(1.0) for _ in range(6)] == [True] * 4 + [False] * 2
    assert g.counts['flood'] == 3
    # One command per state, the normal path, never runs out.
    for k in range(100):
        g.published(4_000_000 + 2_000_000 * k)
        assert g.admit(1.0)
    assert g.counts['flood'] == 3


def test_flood_rate_admits_a_steady_source_at_a_low_publish_rate():
    g = CommandGate(LEG, 100.0, 0.2, 0.02, flood_per_state=4, flood_rate=200.0,
                    flood_burst=10)
    # 100 commands per second for 5 s with no state published: all admitted.
    assert all(g.admit(k * 0.01) for k in range(500))
    # 2000 per second: about 200 per second admitted (no state published).
    admitted = sum(g.admit(5.0 + k * 0.0005) for k in range(2000))
    assert 200 <= admitted <= 200 + 10 + 1
    assert g.counts['flood'] == 2000 - admitted


def test_throttle_counts_what_it_held_back_since_the_last_warning():
    th = Throttle(5.0)
    assert th.check('stale', 0.0) == 0
    assert th.check('stale', 1.0) is None and th.check('stale', 2.0) is None
    assert th.check('flood', 2.5) == 0 and th.check('flood', 3.0) is None
    assert th.check('stale', 5.0) == 2
    assert th.check('stale', 10.0) == 0
    assert th.suppressed == {'stale': 2, 'flood': 1}
    assert th.summary() == 'warnings not logged (throttled): 1 flood, 2 stale'
    assert Throttle(5.0).summary() is None


# -- observation and the run record -----------------------------------------------------------
@pytest.fixture(scope='module', params=['leg', 'quad'])
def stepped(request):
    model = build_model(request.param)
    gait, _ = resolve_gait(None, model.name, model.legs)
    controller = GaitController(gait, servo_builder(model.name), joints=model.joints)
    plant = Plant(model, initial_angles=gait.reference(0.0, model.joints)[0])
    for _ in range(150):
        _, _, currents = controller.command(plant.t, plant.joint_positions(),
                                            plant.joint_velocities())
        plant.set_currents(currents)
        plant.step(2)
    return model, plant, controller


def _plant_sample(record, k, plant, reference, currents):
    # Sample k from the plant's own accessors, each evaluating the state again.
    record.t[k] = plant.t
    record.theta[k] = plant.joint_positions()
    record.omega[k] = plant.joint_velocities()
    record.reference[k] = reference
    record.currents[k] = currents
    record.energies[k] = plant.energies
    record.stored[k] = plant.stored_energy() - plant.initial_energy
    record.residual[k] = plant.power_balance_residual()
    if record.walking:
        record.body[k] = plant.body_state()
        record.stance[k] = [plant.contacts[leg].stance for leg in record.legs]
        traction = plant.traction()
        record.slip[k] = [np.hypot(traction[leg][2], traction[leg][3]) for leg in record.legs]


@pytest.mark.parametrize('plant_powers', [False, True])
def test_stored_sample_is_the_runner_sample(stepped, plant_powers):
    # The sim node's sampler (bond values at hand) agrees with the plant's accessors; the
    # runner's (plant_powers) stores the plant's own numbers bit for bit.
    model, plant, controller = stepped
    ref, _, currents = controller.command(plant.t, plant.joint_positions(),
                                          plant.joint_velocities())
    ours = RunRecord.empty(model, 'g', 1, plant.power_names)
    theirs = RunRecord.empty(model, 'g', 1, plant.power_names)
    obs = StateSampler(plant, plant_powers=plant_powers).observe(plant)
    ours.store(0, obs, ref, currents, plant.t if plant_powers else None)
    _plant_sample(theirs, 0, plant, ref, currents)
    for name in ('theta', 'omega', 'reference', 'currents', 'body', 'stance', 'slip',
                 'energies', 'stored', 'residual'):
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name), err_msg=name)
        if plant_powers:
            assert getattr(ours, name).tobytes() == getattr(theirs, name).tobytes(), name
    assert ours.t[0] == pytest.approx(theirs.t[0], abs=0 if plant_powers else 1e-12)


def test_observation_matches_the_plant(stepped):
    model, plant, _ = stepped
    obs = StateSampler(plant).observe(plant)
    np.testing.assert_array_equal(obs.torque, plant.motor_torques())
    powers = plant.powers()
    assert obs.drive_power.tolist() == [powers[f'drive_{j}'] for j in model.joints]
    labels = contact_labels(model.legs) if model.walking else []
    values = dict(zip(labels, contact_values(obs)))
    for leg, (f_t, f_n, s_t, s_n) in plant.traction().items():
        assert values[f'{leg}/F_t'] == f_t and values[f'{leg}/slip_n'] == s_n
        assert values[f'{leg}/stance'] == float(plant.stance()[leg])
    energy = dict(zip(energy_labels(plant.power_names), energy_values(obs)))
    assert energy['stored_change'] == plant.stored_energy() - plant.initial_energy
    assert energy['power_balance_residual'] == plant.power_balance_residual() < 1e-9
    assert set(plant.power_names) < set(energy)


def test_record_resize_save_and_load(tmp_path, stepped):
    model, plant, controller = stepped
    record = RunRecord.empty(model, 'g', 2, plant.power_names)
    obs = StateSampler(plant).observe(plant)
    for k in range(2):
        record.store(k, obs, obs.theta, np.ones(len(model.joints)) * k)
    grown = record.resized(5)
    assert len(grown.t) == 5 and grown.currents[1].tolist() == [1.0] * len(model.joints)
    assert not grown.currents[2:].any()
    back = load_record(save_record(grown.resized(2), tmp_path / 'r.npz'))
    assert back.joints == model.joints and back.power_names == plant.power_names
    for name in ('t', 'theta', 'currents', 'energies', 'stance'):
        np.testing.assert_array_equal(getattr(back, name), getattr(record, name))
    assert back.meta['parameters'] == record.meta['parameters']


def test_load_record_of_a_bad_file_names_it(tmp_path):
    bad = tmp_path / 'bad.npz'
    bad.write_text('not a record')
    with pytest.raises(ValueError, match='bad.npz: not a run record'):
        load_record(bad)


class _FailingPlant:
    def __init__(self, error=None, y=(0.0,)):
        self.error, self.y = error, np.array(y)

    def step(self, n):
        if self.error:
            raise self.error


@pytest.mark.parametrize('plant, words', [
    (_FailingPlant(SimulationError('quad: integration failed at t = 1.0000 s')),
     'SimulationError: quad: integration failed'),
    (_FailingPlant(OverflowError(34, 'Numerical result out of range')), 'OverflowError'),
    (_FailingPlant(y=(1.0, math.nan)), 'not finite'),
])
def test_advance_reports_integrator_failures(plant, words):
    assert words in advance(plant, 2)


def test_advance_of_a_healthy_plant_returns_none(stepped):
    _, plant, _ = stepped
    assert advance(plant, 1) is None


# -- geometry and messages --------------------------------------------------------------------
@pytest.mark.parametrize('model_id', ['leg', 'biped_single', 'quad'])
def test_leg_points_are_the_closed_form(model_id):
    model = build_model(model_id)
    rng = np.random.default_rng(3)
    theta = rng.uniform(-0.8, 0.8, len(model.joints))
    for leg, points in leg_points(model, theta).items():
        idx = [i for i, j in enumerate(model.joints) if model.leg_of(j) == leg]
        lengths = [model.link_lengths[model.joints[i]] for i in idx]
        x = sum(L * math.sin(theta[i]) for L, i in zip(lengths, idx))
        z = -sum(L * math.cos(theta[i]) for L, i in zip(lengths, idx))
        assert points[0].tolist() == [0.0, 0.0]
        assert points[-1] == pytest.approx([x, z], abs=1e-12)


def test_robot_points_follow_the_body_pose():
    model = build_model('quad')
    theta = np.full(len(model.joints), 0.2)
    yaw = 0.7
    pose = np.array([1.0, -2.0, 0.0, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    world = robot_points(model, pose, theta, lift=0.5)
    local = leg_points(model, theta)
    for leg, (hx, hy) in model.hips.items():
        fx, fz = hx + local[leg][-1][0], local[leg][-1][1]
        expected = [1.0 + math.cos(yaw) * fx - math.sin(yaw) * hy,
                    -2.0 + math.sin(yaw) * fx + math.cos(yaw) * hy, 0.5 + fz]
        assert world[leg][-1] == pytest.approx(expected, abs=1e-12)


def test_markers_show_body_links_and_feet_by_stance():
    model = build_model('quad')
    theta = np.full(len(model.joints), 0.1)
    obs = Observation(
        ns=2_000_000, theta=theta, omega=theta, torque=theta, drive_power=theta,
        energies=np.zeros(3), stored_change=0.0, residual=0.0, body=np.zeros(6),
        pose=np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), twist=np.zeros(6),
        stance=np.array([True, False, True, False]), traction=np.zeros((4, 4)))
    builder = MarkerBuilder(model, hip_height(model, theta))
    markers = builder.build(obs.ns, obs).markers
    assert [m.ns for m in markers] == ['body', 'links', 'feet']
    assert all(m.header.frame_id == 'odom' and m.header.stamp.nanosec == 2_000_000
               for m in markers)
    body, links, feet = markers
    assert (body.scale.x, body.scale.y) == pytest.approx((1.0, 0.5))
    assert len(links.points) == 2 * len(model.joints) and len(feet.points) == 4
    # The deepest foot touches the ground.
    assert min(p.z for p in feet.points) == pytest.approx(0.0, abs=1e-12)
    greens = [c.g > 0.6 for c in feet.colors]
    assert greens == [True, False, True, False]


def test_odometry_message_carries_pose_and_body_twist():
    yaw = -1.2
    pose = np.array([3.0, 4.0, 0.0, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    msg = odometry_msg(1_500_000_000, pose, np.array([0.4, 0.01, 0.0, 0.0, 0.0, 0.05]))
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_000)
    assert yaw_of(msg) == pytest.approx(yaw)
    assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (0.4, 0.05)


def test_read_joint_state_reorders_by_name_and_rejects_bad_input():
    msg = joint_state_msg(0, ['b', 'a'], [2.0, 1.0], [20.0, 10.0])
    theta, omega = read_joint_state(msg, ['a', 'b'])
    assert theta.tolist() == [1.0, 2.0] and omega.tolist() == [10.0, 20.0]
    with pytest.raises(ValueError, match="no joint 'c'"):
        read_joint_state(msg, ['a', 'c'])
    with pytest.raises(ValueError, match='not finite'):
        read_joint_state(joint_state_msg(0, ['a'], [math.nan], [0.0]), ['a'])


def test_contact_labels_follow_the_traction_axes():
    assert contact_labels(['front'])[:3] == ['front/stance', 'front/F_t', 'front/F_n']
    assert contact_labels(['fl'], ('x', 'y'))[3:] == ['fl/slip_x', 'fl/slip_y']


def test_percentiles_summary():
    p = Percentiles(size=3)
    for v in (1.0, 2.0, 3.0, 4.0):
        p.add(v)
    assert p.summary(1e3) == {'n': 3, 'p50': 3000.0, 'p99': pytest.approx(3980.0),
                              'max': 4000.0}
    assert Percentiles().summary()['n'] == 0


def test_state_messages_are_refilled_in_place(stepped):
    model, plant, _ = stepped
    obs = StateSampler(plant).observe(plant)
    legs = model.legs if model.walking else ()
    messages = StateMessages(model.joints, legs, model.traction_axes, plant.power_names)
    first = messages.fill(obs)
    assert first is messages and first.odom is messages.odom
    assert stamp_ns(first.joint_states.header.stamp) == obs.ns == stamp_ns(
        first.clock.clock)
    assert list(first.joint_states.name) == list(model.joints)
    assert first.joint_states.effort.tolist() == obs.torque.tolist()
    assert first.odom.pose.pose.orientation.w == obs.pose[3]
    assert first.odom.twist.twist.angular.z == obs.twist[5]
    assert dict(zip((d.label for d in first.energy.layout.dim), first.energy.data)) == dict(
        zip(energy_labels(plant.power_names), energy_values(obs)))
    assert (first.foot_contacts is None) == (not model.walking)
    later = Observation(**{**obs.__dict__, 'ns': obs.ns + 2_000_000})
    messages.fill(later)
    assert stamp_ns(messages.odom.header.stamp) == obs.ns + 2_000_000
