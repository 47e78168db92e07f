"""Parameter tables: unknown names and values outside their physical range are refused."""

import pytest

from quad_bg_sim.models import build_model, MODELS, ParameterError
from quad_bg_sim.models.parameters import (check_parameters, load_ranges, load_table,
                                           merge_tables, parse_range, range_of)


def _table(tmp_path, body: str, name: str = 'user.yaml'):
    path = tmp_path / name
    path.write_text('source: test\nparameters:\n' + body)
    return path


def test_every_parameter_of_every_default_table_has_a_range_and_is_inside_it():
    for model_id, (_, tables) in MODELS.items():
        for table in tables:
            for name, value in load_table(table).items():
                r = range_of(name)
                assert r is not None, (table, name)
                assert r.contains(value), (table, name, value, r.text())
                assert r.unit and r.description, name


def test_masses_inertias_and_divisors_are_strictly_positive():
    for name in ('M_b', 'm_link', 'I_m', 'I_w', 'I_b', 'I_bx', 'C_m', 'v_reg', 'lift_time',
                 'pad_depth', 'K_pad', 'L_leg'):
        r = range_of(name)
        assert not r.contains(0.0) and not r.contains(-1.0) and r.contains(1.0), name
    for name in ('K_1', 'K_f1', 'R_f', 'mu_f', 'K_m_front_link1', 'R_m'):
        r = range_of(name)
        assert r.contains(0.0) and not r.contains(-1e-9), name


def test_lambda_is_documented_as_unused():
    assert 'not used' in range_of('lambda').description.lower()


@pytest.mark.parametrize('text,inside,outside', [
    ('(0, inf)', [1e-12, 1e30], [0.0, -1.0, float('inf'), float('nan')]),
    ('[0, 1]', [0.0, 1.0], [-1e-12, 1.0 + 1e-12]),
    ('[-1.5, 1.5)', [-1.5], [1.5]),
])
def test_intervals(text, inside, outside):
    r = parse_range('x', text)
    assert all(r.contains(v) for v in inside)
    assert not any(r.contains(v) for v in outside)


@pytest.mark.parametrize('text', ['0, 1', '(1, 0)', '(a, b)', '[0; 1]'])
def test_a_bad_interval_is_refused(text):
    with pytest.raises(ParameterError, match='is not an interval'):
        parse_range('x', text)


def test_a_negative_mass_in_a_file_names_file_value_and_range(tmp_path):
    path = _table(tmp_path, '  M_b: -5\n')
    with pytest.raises(ParameterError) as exc:
        load_table(path)
    message = str(exc.value)
    assert str(path) in message and 'M_b = -5' in message and '(0, inf) kg' in message


@pytest.mark.parametrize('content, words', [
    (b'\xa5\x00\xff random bytes', 'not UTF-8 text'),
    (b'parameters: [\n', 'not valid YAML'),
])
def test_a_table_that_is_not_yaml_text_names_the_file(tmp_path, content, words):
    path = tmp_path / 'bad.yaml'
    path.write_bytes(content)
    with pytest.raises(ParameterError, match=f'^{path}: {words}$'):
        load_table(path)


def test_a_non_finite_value_is_refused(tmp_path):
    with pytest.raises(ParameterError, match=r'I_w = nan is outside'):
        load_table(_table(tmp_path, '  I_w: .nan\n'))


def test_an_unknown_name_in_a_file_gives_a_close_match(tmp_path):
    path = _table(tmp_path, '  M_bb: 600.0\n')
    with pytest.raises(ParameterError, match=r"user.yaml: unknown parameter 'M_bb' \(did you "
                                             r"mean 'M_b'\?\)"):
        load_table(path)


def test_a_file_for_another_model_is_refused_for_this_one():
    with pytest.raises(ParameterError, match=r'table_4_6_quad3d.yaml \(model quad\): unknown '
                                             r"parameter 'I_bx'"):
        build_model('quad', ('table_4_6_quad3d.yaml', 'planar_contact.yaml'))


def test_a_model_accepts_its_own_tables_given_explicitly():
    model = build_model('quad', ('table_3_3_planar.yaml', 'planar_contact.yaml'))
    assert model.parameters['M_b'] == 600.0


def test_an_override_outside_its_range_names_its_source():
    with pytest.raises(ParameterError, match=r'^--set: parameter mu_f = -0.1 is outside its '
                                             r'range \[0, inf\)'):
        build_model('quad', overrides={'mu_f': -0.1})
    with pytest.raises(ParameterError, match=r'^parameter parameter_overrides: parameter M_b'):
        build_model('quad', overrides={'M_b': 0.0},
                    overrides_source='parameter parameter_overrides')


def test_an_unknown_override_gives_a_close_match():
    with pytest.raises(ParameterError, match=r"--set: unknown parameter 'mu_F' \(did you mean "
                                             r"'mu_f'\?\)"):
        merge_tables({'mu_f': 0.7, 'K_1': 10.0}, overrides={'mu_F': 0.5})


def test_check_parameters_with_known_names():
    check_parameters({'K_1': 3.0}, 'x', known={'K_1'})
    with pytest.raises(ParameterError, match=r"x: unknown parameter 'K_2' \(did you mean"):
        check_parameters({'K_2': 3.0}, 'x', known={'K_1'})


def test_the_ranges_file_loads():
    assert len(load_ranges()) > 30
