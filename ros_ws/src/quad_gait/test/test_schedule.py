"""Tests of the quartic schedules: the fit, the periodic evaluation and the knot-table file."""

import copy
import math

import numpy as np
import pytest
import yaml

from quad_gait.config import config_path
from quad_gait.schedule import fit_quartic, load_knot_table, Schedule

# Thesis Eq. 3.9-3.12 as printed (4 decimals), highest power first.
THESIS_COEFFICIENTS = {
    'SF1': [-4.1045, 6.3509, -3.1115, 0.8651, 0.1047],
    'SF2': [1.8198, -16.2177, 20.0207, -5.6228, 0.1047],
    'SF3': [4.4651, -6.8821, 3.2073, -0.7903, 0.3839],
    'SF4': [21.7451, -36.2261, 19.3993, -4.9183, 0.8832],
}
# Table 3.1, columns.
TABLE_3_1 = {
    'SF1': [0.1047, 0.2097, 0.2967, 0.3839, 0.1047],
    'SF2': [0.1047, -0.2960, 0.3850, 0.8832, 0.1047],
    'SF3': [0.3839, 0.2967, 0.2094, 0.1047, 0.3839],
    'SF4': [0.8832, 0.3850, 0.1047, -0.2960, 0.8832],
}
KNOT_TIMES = [0.0, 0.25, 0.5, 0.75, 1.0]
# Half a unit of the printed last digit, plus one unit for the thesis' own rounding of it.
PRINTED_TOLERANCE = 1.5e-4


@pytest.fixture(scope='module')
def schedules():
    return load_knot_table()


def test_default_table_is_the_package_config(schedules):
    assert config_path('knots_table_3_1.yaml').is_file()
    assert list(schedules) == ['SF1', 'SF2', 'SF3', 'SF4']
    assert schedules['SF1'].label == 'Link1, first step'
    assert (schedules['SF4'].link, schedules['SF4'].pattern) == ('link2', 'second_step')
    assert all(s.period == 1.0 for s in schedules.values())


@pytest.mark.parametrize('sid', sorted(THESIS_COEFFICIENTS))
def test_fit_reproduces_thesis_polynomials(schedules, sid):
    np.testing.assert_allclose(schedules[sid].coefficients, THESIS_COEFFICIENTS[sid],
                               rtol=0.0, atol=PRINTED_TOLERANCE)


@pytest.mark.parametrize('sid', sorted(TABLE_3_1))
def test_fit_passes_through_the_knots(schedules, sid):
    s = schedules[sid]
    np.testing.assert_allclose(np.polyval(s.coefficients, KNOT_TIMES), TABLE_3_1[sid],
                               rtol=0.0, atol=1e-12)
    # The periodic evaluation hits the interior knots too.
    for t, value in zip(KNOT_TIMES[:-1], TABLE_3_1[sid]):
        assert s.evaluate(t)[0] == pytest.approx(value, abs=1e-12)


def test_fit_recovers_a_known_quartic_at_uneven_knots():
    coefficients = np.array([0.7, -1.3, 2.0, 0.25, -0.4])
    times = np.array([-0.3, 0.1, 0.45, 1.2, 2.0])
    np.testing.assert_allclose(fit_quartic(times, np.polyval(coefficients, times)),
                               coefficients, atol=1e-10)


def test_first_and_second_step_are_anti_phase(schedules):
    # MODEL.md 5: the first step at t = 0.5 and the second at t = 0.25 are the same pose (one
    # in swing, one in stance), and the second step starts at the first step's peak.
    for link1, link2 in (('SF1', 'SF3'), ('SF2', 'SF4')):
        for t_first, t_second in ((0.5, 0.25), (0.75, 0.0)):
            assert schedules[link1].evaluate(t_first)[0] == pytest.approx(
                schedules[link2].evaluate(t_second)[0], abs=1e-12)


def test_periodic(schedules):
    s = schedules['SF2']
    for t in np.linspace(0.0, 0.999, 37):
        for k in (1, 2, 7):
            np.testing.assert_allclose(s.evaluate(t + k * s.period), s.evaluate(t),
                                       rtol=0.0, atol=1e-9)
    # At a step boundary the new step starts: angle continuous (both ends are the same knot),
    # rate restarts at the step's initial rate.
    angle, rate, _ = s.evaluate(1.0)
    assert angle == pytest.approx(0.1047, abs=1e-12)
    assert rate == pytest.approx(s.coefficients[3], abs=1e-12)
    assert s.end_angle == pytest.approx(0.1047, abs=1e-12)
    assert s.start_angle == 0.1047


@pytest.mark.parametrize('sid', sorted(TABLE_3_1))
def test_derivatives_match_finite_differences(schedules, sid):
    s = schedules[sid]
    h = 1e-5
    for t in np.linspace(0.02, 0.98, 25) + 3.0:
        angle_m, rate_m, _ = s.evaluate(t - h)
        angle_p, rate_p, _ = s.evaluate(t + h)
        _, rate, accel = s.evaluate(t)
        assert rate == pytest.approx((angle_p - angle_m) / (2 * h), abs=1e-6)
        assert accel == pytest.approx((rate_p - rate_m) / (2 * h), abs=1e-5)


def test_rate_jumps_at_step_boundary(schedules):
    # The quartics are not periodic in rate: the servo has to take these kinks.
    s = schedules['SF1']
    assert s.polynomial(0.0)[1] == pytest.approx(0.8651, abs=1e-3)
    assert s.polynomial(1.0)[1] == pytest.approx(-2.7232, abs=1e-3)


def test_before_start_holds_initial_angle(schedules):
    s = schedules['SF3']
    assert s.evaluate(-0.3) == (pytest.approx(0.3839, abs=1e-12), 0.0, 0.0)
    angle, rate, accel = s.evaluate_array(np.array([-5.0, -1e-9]))
    np.testing.assert_allclose(angle, 0.3839, atol=1e-12)
    assert np.all(rate == 0.0) and np.all(accel == 0.0)


def test_evaluate_array_matches_scalar(schedules):
    s = schedules['SF4']
    t = np.concatenate([np.linspace(-1.0, 9.999, 401), [0.0, 1.0, 2.0, 4.75]]).reshape(5, -1)
    angle, rate, accel = s.evaluate_array(t)
    assert angle.shape == rate.shape == accel.shape == t.shape
    expected = np.array([s.evaluate(x) for x in t.ravel()]).T
    np.testing.assert_allclose(angle.ravel(), expected[0], atol=1e-12)
    np.testing.assert_allclose(rate.ravel(), expected[1], atol=1e-12)
    np.testing.assert_allclose(accel.ravel(), expected[2], atol=1e-12)


def test_schedule_value_semantics(schedules):
    s = schedules['SF1']
    same = Schedule(name='SF1', coefficients=list(s.coefficients), period=1.0,
                    label=s.label, link=s.link, pattern=s.pattern)
    assert same == s and hash(same) == hash(s)
    assert Schedule('SF1', s.coefficients + 1e-3) != s
    with pytest.raises(ValueError):
        s.coefficients[0] = 1.0


@pytest.mark.parametrize('times, values, match', [
    ([0, 0.25, 0.5, 0.75], [1, 2, 3, 4], 'knot_times'),
    ([0, 0.25, 0.5, 0.75, 1, 2], [1, 2, 3, 4, 5, 6], 'knot_times'),
    (KNOT_TIMES, [1, 2, 3, 4], 'knot_values'),
    ([[0, 0.25, 0.5, 0.75, 1]], [1, 2, 3, 4, 5], 'knot_times'),
    ([0, 0.25, 0.25, 0.75, 1], [1, 2, 3, 4, 5], 'repeated'),
    ([0, 0.25, math.nan, 0.75, 1], [1, 2, 3, 4, 5], 'knot_times'),
    (KNOT_TIMES, [1, 2, math.inf, 4, 5], 'knot_values'),
])
def test_fit_rejects_bad_knots(times, values, match):
    with pytest.raises(ValueError, match=match):
        fit_quartic(times, values)


@pytest.mark.parametrize('kwargs', [
    {'coefficients': [1, 2, 3, 4]},
    {'coefficients': [1, 2, math.nan, 4, 5]},
    {'coefficients': [1, 2, 3, 4, 5], 'period': 0.0},
    {'coefficients': [1, 2, 3, 4, 5], 'period': math.inf},
])
def test_schedule_rejects_bad_values(kwargs):
    with pytest.raises(ValueError, match="schedule 'X'"):
        Schedule(name='X', **kwargs)


def _table_data():
    with open(config_path('knots_table_3_1.yaml'), encoding='utf-8') as f:
        return yaml.safe_load(f)


def _write(tmp_path, data):
    path = tmp_path / 'knots.yaml'
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


def test_custom_table_loads(tmp_path):
    data = _table_data()
    data['step_period'] = 2.0
    data['knot_times'] = [0.0, 0.5, 1.0, 1.5, 2.0]
    data['schedules'] = {'A': {'name': 'ramp', 'link': 'link1', 'pattern': 'p',
                               'values': [0.0, 0.5, 1.0, 1.5, 2.0]}}
    s = load_knot_table(_write(tmp_path, data))['A']
    # Knots on a straight line fit a straight line.
    np.testing.assert_allclose(s.coefficients, [0, 0, 0, 1, 0], atol=1e-12)
    assert s.period == 2.0 and s.end_angle == pytest.approx(2.0)
    assert s.evaluate(2.5)[0] == pytest.approx(0.5)


def _set(path, value):
    def mutate(data):
        node = data
        for key in path[:-1]:
            node = node[key]
        if value is KeyError:
            del node[path[-1]]
        else:
            node[path[-1]] = value
    return mutate


@pytest.mark.parametrize('mutate, key', [
    (_set(('step_period',), KeyError), 'step_period'),
    (_set(('step_period',), -1.0), 'step_period'),
    (_set(('step_period',), 'one'), 'step_period'),
    (_set(('knot_times',), [0, 0.5, 1]), 'knot_times'),
    (_set(('knot_times',), [0, 0.5, 0.25, 0.75, 1]), 'knot_times'),
    (_set(('knot_times',), [0, 0.25, 0.5, 0.75, 1.5]), 'knot_times'),
    (_set(('knot_times', 2), float('nan')), 'knot_times[2]'),
    (_set(('knot_times', 2), True), 'knot_times[2]'),
    (_set(('schedules',), {}), 'schedules'),
    (_set(('schedules',), ['SF1']), 'schedules'),
    (_set(('schedules', 'SF1', 'values'), KeyError), 'schedules.SF1.values'),
    (_set(('schedules', 'SF1', 'values'), [1, 2, 3, 4]), 'schedules.SF1.values'),
    (_set(('schedules', 'SF2', 'values', 3), 'x'), 'schedules.SF2.values[3]'),
    (_set(('schedules', 'SF3', 'values', 0), float('inf')), 'schedules.SF3.values[0]'),
    (_set(('schedules', 'SF3', 'link'), 'link3'), 'schedules.SF3.link'),
    (_set(('schedules', 'SF4', 'name'), ''), 'schedules.SF4.name'),
    (_set(('schedules', 'SF4', 'pattern'), 3), 'schedules.SF4.pattern'),
    (_set(('schedules', 'SF4', 'colour'), 'red'), 'schedules.SF4.colour'),
    (_set(('schedules', 'SF4'), [1, 2]), 'schedules.SF4'),
    (_set(('period',), 1.0), 'period'),
])
def test_bad_table_names_file_and_key(tmp_path, mutate, key):
    data = copy.deepcopy(_table_data())
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ValueError) as info:
        load_knot_table(path)
    message = str(info.value)
    assert str(path) in message and repr(key) in message
    assert '\n' not in message


@pytest.mark.parametrize('text', ['schedules: [unclosed', '- a list\n- not a mapping\n', ''])
def test_unreadable_table_names_file(tmp_path, text):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=str(path)):
        load_knot_table(path)


def test_missing_table_names_file(tmp_path):
    with pytest.raises(ValueError, match='cannot read'):
        load_knot_table(tmp_path / 'nope.yaml')


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_evaluate_rejects_non_finite_time(schedules, bad):
    with pytest.raises(ValueError, match="schedule 'SF1': time must be finite"):
        schedules['SF1'].evaluate(bad)
    with pytest.raises(ValueError, match="schedule 'SF1': times must be finite"):
        schedules['SF1'].evaluate_array(np.array([0.0, bad]))
