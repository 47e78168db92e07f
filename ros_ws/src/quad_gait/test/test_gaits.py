"""Tests of the gait definitions: patterns per leg and slot, hold, mirroring, the file."""

import copy
import time

import numpy as np
import pytest
import yaml

from quad_gait.config import config_path
from quad_gait.gaits import (Gait, load_gaits, load_models, mirror_leg, mirror_name,
                             Pattern, resolve_gait, split_joint)
from quad_gait.schedule import load_knot_table, Schedule

QUAD_LEGS = ('front_left', 'front_right', 'rear_left', 'rear_right')
QUAD_JOINTS = [f'{leg}_link{k}' for leg in QUAD_LEGS for k in (1, 2)]
# Inside the slots, away from the boundaries where the reference restarts.
TIMES = np.concatenate([k + np.linspace(0.0, 0.99, 23) for k in range(4)])


@pytest.fixture(scope='module')
def gaits():
    return load_gaits()


@pytest.fixture(scope='module')
def schedules():
    return load_knot_table()


def _expected(schedules, t, joints, pattern_of_leg):
    """Build the reference straight from the schedules; pattern_of_leg(leg) -> (SFa, SFb)."""
    out = []
    for joint in joints:
        leg, link = split_joint(joint)
        pair = pattern_of_leg(leg)
        out.append(schedules[pair[0] if link == 'link1' else pair[1]].evaluate(t))
    return np.array(out).T


FIRST = ('SF1', 'SF2')
SECOND = ('SF3', 'SF4')


def test_shipped_gaits(gaits):
    assert list(gaits) == ['swing', 'walk', 'trot', 'pace', 'bound', 'amble']
    assert gaits['swing'].models == ('leg',)
    assert gaits['walk'].models == ('biped_single', 'biped')
    for name in ('trot', 'pace', 'bound', 'amble'):
        assert gaits[name].models == ('quad', 'quad3d', 'quad3d_held')
        assert gaits[name].legs == QUAD_LEGS
    assert gaits['amble'].n_slots == 4 and gaits['amble'].cycle_duration == 4.0
    assert gaits['trot'].period == 1.0 and gaits['trot'].cycle_duration == 1.0
    # The notes say where the thesis uses the other label.
    assert '4.4.2' in gaits['pace'].note and '"bound"' in gaits['pace'].note
    assert '4.4.3' in gaits['bound'].note and '"pace"' in gaits['bound'].note
    assert '4.4.1' in gaits['trot'].note and '4.4.4' in gaits['amble'].note


@pytest.mark.parametrize('gait, pairs', [
    # Leg 1 front_left, Leg 2 front_right, Leg 3 rear_left, Leg 4 rear_right.
    ('trot', {'front_left': FIRST, 'rear_right': FIRST,
              'front_right': SECOND, 'rear_left': SECOND}),
    ('pace', {'front_left': FIRST, 'rear_left': FIRST,
              'front_right': SECOND, 'rear_right': SECOND}),
    ('bound', {'front_left': FIRST, 'front_right': FIRST,
               'rear_left': SECOND, 'rear_right': SECOND}),
])
def test_quadruped_pairs_follow_their_patterns(gaits, schedules, gait, pairs):
    g = gaits[gait]
    for t in TIMES:
        theta, rate, accel = g.reference(t, QUAD_JOINTS)
        expected = _expected(schedules, t, QUAD_JOINTS, pairs.get)
        np.testing.assert_allclose(theta, expected[0], atol=1e-12)
        np.testing.assert_allclose(rate, expected[1], atol=1e-12)
        np.testing.assert_allclose(accel, expected[2], atol=1e-12)


def test_walk_two_link_and_single_link(gaits, schedules):
    g = gaits['walk']
    pairs = {'front': FIRST, 'rear': SECOND}.get
    for joints in (['front_link1', 'front_link2', 'rear_link1', 'rear_link2'],
                   ['front_link', 'rear_link']):
        for t in TIMES:
            got = np.array(g.reference(t, joints))
            np.testing.assert_allclose(got, _expected(schedules, t, joints, pairs), atol=1e-12)
    # The single-link leg follows the link2 schedule (MODEL.md 6).
    assert g.reference(0.3, ['front_link'])[0][0] == pytest.approx(
        schedules['SF2'].evaluate(0.3)[0], abs=1e-12)


def test_swing(gaits, schedules):
    theta = gaits['swing'].reference(2.4, ['leg_link2', 'leg_link1'])[0]
    np.testing.assert_allclose(theta, [schedules['SF2'].evaluate(0.4)[0],
                                       schedules['SF1'].evaluate(0.4)[0]], atol=1e-12)


def test_joint_order_is_respected(gaits):
    g = gaits['trot']
    forward = np.array(g.reference(0.37, QUAD_JOINTS))
    backward = np.array(g.reference(0.37, QUAD_JOINTS[::-1]))
    np.testing.assert_array_equal(backward, forward[:, ::-1])


def test_reference_shapes_and_before_start(gaits, schedules):
    g = gaits['trot']
    theta, rate, accel = g.reference(-2.0, QUAD_JOINTS)
    assert theta.shape == rate.shape == accel.shape == (8,)
    expected = _expected(schedules, 0.0, QUAD_JOINTS, {
        'front_left': FIRST, 'rear_right': FIRST,
        'front_right': SECOND, 'rear_left': SECOND}.get)[0]
    np.testing.assert_allclose(theta, expected, atol=1e-12)
    assert not rate.any() and not accel.any()
    # The arrays returned are the caller's: writing to them changes nothing inside.
    theta[:] = 99.0
    assert g.reference(-1.0, QUAD_JOINTS)[0][0] != 99.0


@pytest.mark.parametrize('name', ['trot', 'amble', 'walk'])
def test_reference_is_periodic_and_differentiable(gaits, name):
    g = gaits[name]
    joints = QUAD_JOINTS if g.legs == QUAD_LEGS else ['front_link1', 'front_link2',
                                                      'rear_link1', 'rear_link2']
    h = 1e-5
    for t in TIMES:
        now = np.array(g.reference(t, joints))
        later = np.array(g.reference(t + 3 * g.cycle_duration, joints))
        np.testing.assert_allclose(later, now, atol=1e-9)
        if (t % g.period) > 2 * h:
            minus = np.array(g.reference(t - h, joints))
            plus = np.array(g.reference(t + h, joints))
            np.testing.assert_allclose(now[1], (plus[0] - minus[0]) / (2 * h), atol=1e-6)
            np.testing.assert_allclose(now[2], (plus[1] - minus[1]) / (2 * h), atol=1e-4)


def test_amble_moves_one_leg_per_slot_in_order_1_4_2_3(gaits, schedules):
    g = gaits['amble']
    order = ['front_left', 'rear_right', 'front_right', 'rear_left']
    hold = np.array([schedules['SF1'].end_angle, schedules['SF2'].end_angle])
    for slot, mover in enumerate(order):
        times = slot + np.linspace(0.0, 0.999, 200)
        refs = np.array([g.reference(t, QUAD_JOINTS) for t in times])  # (time, 3, joint)
        for j, joint in enumerate(QUAD_JOINTS):
            leg, _ = split_joint(joint)
            angles = refs[:, 0, j]
            if leg == mover:
                assert np.ptp(angles) > 0.1, (slot, joint)
                pair = FIRST[0] if joint.endswith('1') else FIRST[1]
                np.testing.assert_allclose(
                    angles, schedules[pair].evaluate_array(times - slot)[0], atol=1e-12)
            else:
                np.testing.assert_array_equal(angles, hold[int(joint[-1]) - 1])
                assert not refs[:, 1:, j].any(), (slot, joint)
    for line, leg in zip(g.describe().splitlines(), QUAD_LEGS):
        assert line.startswith(f'amble: {leg} (Leg ') and line.count('first_step') == 1


def test_hold_keeps_most_recent_end_angle_cyclically():
    # theta = t on one pattern: it ends at 1, not where it starts, so hold has to pick the end.
    ramp = Schedule('R', [0, 0, 0, 1.0, 0], label='ramp')
    down = Schedule('D', [0, 0, 0, -1.0, 3.0], label='down')
    up = Pattern('up', ramp, ramp)
    back = Pattern('back', down, down)
    g = Gait('test', {'a': (Pattern('hold'), up, Pattern('hold'), back, Pattern('hold'))})
    # slot 0 looks back cyclically to slot 3 (ends at 2); slot 2 to slot 1 (ends at 1).
    for t, angle in ((0.5, 2.0), (1.25, 0.25), (2.5, 1.0), (3.5, 2.5), (4.5, 2.0), (5.5, 2.0)):
        theta, rate, accel = g.reference(t, ['a_link1', 'a_link2', 'a_link'])
        np.testing.assert_allclose(theta, angle, atol=1e-12)
    assert g.hold_angle('a', 0, 'link1') == 2.0
    # Before the start the leg waits where slot 0 starts: the hold angle.
    np.testing.assert_allclose(g.reference(-1.0, ['a_link1'])[0], 2.0)


def test_describe_one_line_per_leg(gaits):
    lines = gaits['trot'].describe().splitlines()
    assert lines == [
        'trot: front_left (Leg 1): slot 1 first_step (SF1, SF2)',
        'trot: front_right (Leg 2): slot 1 second_step (SF3, SF4)',
        'trot: rear_left (Leg 3): slot 1 second_step (SF3, SF4)',
        'trot: rear_right (Leg 4): slot 1 first_step (SF1, SF2)',
    ]
    assert gaits['walk'].describe().splitlines()[1] == 'walk: rear: slot 1 second_step (SF3, SF4)'


def test_mirrored_pace_is_the_left_right_swap(gaits):
    pace = gaits['pace']
    mirrored = pace.mirrored()
    assert mirrored.name == 'pace_mirrored' and mirrored.legs == pace.legs
    assert {leg: mirrored.pattern_names(leg) for leg in mirrored.legs} == {
        'front_left': ('second_step',), 'front_right': ('first_step',),
        'rear_left': ('second_step',), 'rear_right': ('first_step',)}
    swapped = [f'{mirror_leg(leg)}_link{k}' for leg in QUAD_LEGS for k in (1, 2)]
    for t in TIMES:
        np.testing.assert_array_equal(np.array(mirrored.reference(t, QUAD_JOINTS)),
                                      np.array(pace.reference(t, swapped)))
    twice = mirrored.mirrored()
    assert twice.name == 'pace' and twice.slots == pace.slots and twice.legs == pace.legs
    # Trot's diagonal pairs swap as pairs; walk has no sides and stays what it is.
    assert gaits['walk'].mirrored().slots == gaits['walk'].slots
    assert mirror_leg('rear_right') == 'rear_left' and mirror_leg('front') == 'front'


def test_reference_is_fast(gaits):
    g = gaits['amble']
    g.reference(0.1, QUAD_JOINTS)
    start = time.perf_counter()
    for k in range(2000):
        g.reference(k * 1e-3, QUAD_JOINTS)
    # Runs at 1 kHz in the gait node; a generous bound for a loaded two-core machine.
    assert (time.perf_counter() - start) / 2000 < 2e-4


@pytest.mark.parametrize('joint, match', [
    ('front_left_link1', "leg 'front_left' is not in the gait"),
    ('front_knee', 'expected <leg>_link1'),
    ('_link1', 'expected <leg>_link1'),
])
def test_reference_rejects_unknown_joints(gaits, joint, match):
    with pytest.raises(ValueError, match=match) as info:
        gaits['walk'].reference(0.1, ['front_link1', joint])
    if 'front_left' in joint:
        assert "gait 'walk'" in str(info.value)


@pytest.mark.parametrize('bad', [float('nan'), float('inf')])
def test_reference_rejects_non_finite_time(gaits, bad):
    with pytest.raises(ValueError, match="gait 'trot': reference time must be finite"):
        gaits['trot'].reference(bad, QUAD_JOINTS)


def test_split_joint():
    assert split_joint('rear_right_link2') == ('rear_right', 'link2')
    assert split_joint('front_link') == ('front', 'link2')
    assert split_joint('leg_link1') == ('leg', 'link1')


@pytest.mark.parametrize('slots, key', [
    ({}, 'legs'),
    ({'a': ()}, 'legs.a'),
    ({'a': (Pattern('hold'), Pattern('hold'))}, 'legs.a'),
])
def test_gait_rejects_bad_slots(schedules, slots, key):
    with pytest.raises(ValueError, match=f"gait 'g': key '{key}'"):
        Gait('g', slots)


def test_gait_rejects_unequal_slots_and_periods(schedules):
    step = Pattern('step', schedules['SF1'], schedules['SF2'])
    with pytest.raises(ValueError, match="gait 'g': key 'legs': legs list unequal"):
        Gait('g', {'a': (step,), 'b': (step, step)})
    slow = Schedule('S', schedules['SF1'].coefficients, period=2.0)
    with pytest.raises(ValueError, match='unequal periods'):
        Gait('g', {'a': (step,), 'b': (Pattern('slow', slow, slow),)})
    with pytest.raises(ValueError, match='both link1 and link2'):
        Pattern('half', schedules['SF1'])


def _gaits_data():
    with open(config_path('gaits.yaml'), encoding='utf-8') as f:
        return yaml.safe_load(f)


def _write(tmp_path, data):
    path = tmp_path / 'gaits.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    # The knot table is named relative to the gaits file.
    (tmp_path / 'knots_table_3_1.yaml').write_text(
        config_path('knots_table_3_1.yaml').read_text())
    return path


def test_user_gait_from_file(tmp_path):
    data = _gaits_data()
    data['gaits']['gallop'] = {'models': ['biped'], 'note': 'a user gait',
                               'legs': {'rear': ['hold', 'second_step'],
                                        'front': ['first_step', 'first_step']}}
    g = load_gaits(_write(tmp_path, data))['gallop']
    assert g.legs == ('front', 'rear') and g.cycle_duration == 2.0
    assert g.pattern_names('rear') == ('hold', 'second_step')


@pytest.mark.parametrize('mutate, key', [
    (lambda d: d['gaits']['trot']['legs'].update(middle=['first_step']), 'gaits.trot.legs.middle'),
    (lambda d: d['gaits']['trot']['legs'].pop('rear_left'), 'gaits.trot.legs.rear_left'),
    (lambda d: d['gaits']['pace']['legs'].update(rear_left=['frist_step']),
     'gaits.pace.legs.rear_left[0]'),
    (lambda d: d['gaits']['pace']['legs'].update(rear_left=[]), 'gaits.pace.legs.rear_left'),
    (lambda d: d['gaits']['pace']['legs'].update(rear_left='first_step'),
     'gaits.pace.legs.rear_left'),
    (lambda d: d['gaits']['amble']['legs'].update(rear_left=['hold', 'first_step']), 'legs'),
    (lambda d: d['gaits']['amble']['legs'].update(rear_left=['hold'] * 4), 'legs.rear_left'),
    (lambda d: d['gaits']['bound'].update(models=['hexapod']), 'gaits.bound.models'),
    (lambda d: d['gaits']['bound'].update(models=[]), 'gaits.bound.models'),
    (lambda d: d['gaits']['bound'].update(gaits=1), 'gaits.bound.gaits'),
    (lambda d: d['gaits']['bound'].pop('legs'), 'gaits.bound.legs'),
    (lambda d: d['gaits']['bound'].update(note=3), 'gaits.bound.note'),
    (lambda d: d['gaits']['swing'].update(models=['leg', 'biped']), 'gaits.swing.legs.leg'),
    (lambda d: d['patterns'].update(first_step={'link1': 'SF9', 'link2': 'SF2'}),
     'patterns.first_step.link1'),
    (lambda d: d['patterns'].update(first_step={'link1': 'SF2', 'link2': 'SF1'}),
     'patterns.first_step.link1'),
    (lambda d: d['patterns'].update(first_step={'link1': 'SF1'}), 'patterns.first_step.link2'),
    (lambda d: d['patterns'].update(hold='stay'), 'patterns.hold'),
    (lambda d: d['models'].update(quad=['front_left', 'front_left']), 'models.quad'),
    (lambda d: d.pop('knot_table'), 'knot_table'),
    (lambda d: d.pop('gaits'), 'gaits'),
    (lambda d: d.update(gaits={}), 'gaits'),
    (lambda d: d.update(extra=1), 'extra'),
])
def test_bad_gaits_file_names_file_and_key(tmp_path, mutate, key):
    _assert_refused(tmp_path, mutate, key, load_gaits)


def _assert_refused(tmp_path, mutate, key, load):
    data = copy.deepcopy(_gaits_data())
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ValueError) as info:
        load(path)
    message = str(info.value)
    assert str(path) in message and f"{key}'" in message, message
    assert '\n' not in message


def test_bad_gait_errors_name_the_gait(tmp_path):
    data = _gaits_data()
    data['gaits']['amble']['legs']['rear_left'] = ['hold', 'first_step']
    with pytest.raises(ValueError, match="gait 'amble': key 'legs': legs list unequal"):
        load_gaits(_write(tmp_path, data))


def test_bad_knot_table_named_by_gaits_file(tmp_path):
    data = _gaits_data()
    data['knot_table'] = 'missing.yaml'
    with pytest.raises(ValueError, match='missing.yaml: cannot read'):
        load_gaits(_write(tmp_path, data))


def test_schedules_can_be_given(tmp_path, schedules):
    ramp = Schedule('SF1', [0, 0, 0, 1.0, 0], link='link1')
    custom = dict(schedules, SF1=ramp)
    g = load_gaits(config_path('gaits.yaml'), schedules=custom)['swing']
    assert g.reference(0.5, ['leg_link1'])[0][0] == pytest.approx(0.5)


# -- the model table and gait resolution ------------------------------------------------------
# The default gaits the runner and the simulator node used before they were data.
DEFAULTS = {'leg': 'swing', 'biped_single': 'walk', 'biped': 'walk', 'quad': 'trot',
            'quad3d': 'pace', 'quad3d_held': 'pace'}


def test_model_table_lists_every_model_with_its_legs_and_default():
    table = load_models()
    assert list(table) == list(DEFAULTS)
    assert {m: e.default_gait for m, e in table.items()} == DEFAULTS
    assert table['quad'].legs == QUAD_LEGS and table['biped'].legs == ('front', 'rear')
    assert table['leg'].legs == ('leg',) and table['quad3d_held'].name == 'quad3d_held'


@pytest.mark.parametrize('model', list(DEFAULTS))
def test_no_gait_name_takes_the_models_default(model):
    legs = load_models()[model].legs
    gait, resolved = resolve_gait(None, model, legs)
    assert gait.name == DEFAULTS[model] and resolved == model
    assert resolve_gait(None, model)[0].name == DEFAULTS[model]


@pytest.mark.parametrize('args, words', [
    (('gallop', 'quad'), "unknown gait 'gallop' (valid: amble, bound, pace, swing, trot, walk)"),
    ((None, None), "unknown gait 'None'"),
    # With the model's legs (the simulator's callers): the first leg the gait lacks.
    (('walk', 'quad', QUAD_LEGS), "gait 'walk' does not define leg 'front_left' of model 'quad'"
                                  ' (gaits for it: amble, bound, pace, trot)'),
    (('trot', 'leg', ('leg',)), "gait 'trot' does not define leg 'leg' of model 'leg' "
                                '(gaits for it: swing)'),
    # With a model id only (the gait node): the gait must list the model.
    (('trot', 'leg'), "gait 'trot' does not apply to model 'leg' (gaits for it: swing; the "
                      "gait's models: quad, quad3d, quad3d_held)"),
    (('trot', 'hexapod'), "gait 'trot' does not apply to model 'hexapod' (gaits for it: none;"),
    # Legs that fit but a model the gait does not list: the union of both checks refuses it.
    (('walk', 'quad', ('front', 'rear')), "gait 'walk' does not apply to model 'quad'"),
])
def test_resolve_gait_refuses_with_one_line(args, words):
    with pytest.raises(ValueError) as info:
        resolve_gait(*args)
    assert words in str(info.value) and '\n' not in str(info.value)


def test_resolve_gait_model_defaults_to_the_gaits_first_and_mirrors():
    assert resolve_gait('walk', '')[1] == 'biped_single'
    gait, model = resolve_gait('pace', 'quad3d', mirrored=True)
    assert gait.name == 'pace_mirrored' and model == 'quad3d'
    assert gait.slots == load_gaits()['pace'].mirrored().slots


def test_mirror_name_adds_or_removes_the_suffix():
    assert mirror_name('pace') == 'pace_mirrored'
    assert mirror_name('pace_mirrored') == 'pace'
    assert mirror_name(mirror_name('trot')) == 'trot'


def test_a_row_with_legs_only_defaults_to_the_first_gait_listing_the_model(tmp_path):
    data = _gaits_data()
    data['models']['quad'] = list(QUAD_LEGS)
    data['gaits'] = {'amble': data['gaits']['amble'], **data['gaits']}
    path = _write(tmp_path, data)
    assert load_models(path)['quad'].default_gait is None
    assert resolve_gait(None, 'quad', QUAD_LEGS, path)[0].name == 'amble'
    assert resolve_gait(None, 'quad3d', QUAD_LEGS, path)[0].name == 'pace'


@pytest.mark.parametrize('mutate, key', [
    (lambda d: d['models']['quad'].update(default_gait='walk'), 'models.quad.default_gait'),
    (lambda d: d['models']['quad'].update(default_gait='gallop'), 'models.quad.default_gait'),
    (lambda d: d['models']['quad'].update(default_gait=3), 'models.quad.default_gait'),
    (lambda d: d['models']['quad'].update(legs=[]), 'models.quad.legs'),
    (lambda d: d['models']['quad'].pop('legs'), 'models.quad.legs'),
    (lambda d: d['models']['quad'].update(gait='trot'), 'models.quad.gait'),
])
def test_bad_model_table_names_file_and_key(tmp_path, mutate, key):
    _assert_refused(tmp_path, mutate, key, load_models)
