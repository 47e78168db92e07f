"""Every bad graph fails with a one-line error that names the element at fault."""

import random
import subprocess
import sys

import pytest

from quad_bg_sim.bondgraph import BondGraph, BondGraphError
from quad_bg_sim.bondgraph.causality import assign_causality
from quad_bg_sim.bondgraph.equations import derive
from quad_bg_sim.bondgraph.loader import graph_from_dict, load_graph


def _raises(match: str):
    return pytest.raises(BondGraphError, match=match)


def _one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert '\n' not in text
    return text


def test_unknown_kind():
    g = BondGraph('x')
    with _raises(r"element 'spring': unknown kind 'K'") as e:
        g.add('K', 'spring')
    _one_line(e)


def test_missing_parameter():
    g = BondGraph('x')
    with _raises(r"element 'mass' \(I\): missing parameter 'inertia'"):
        g.add('I', 'mass')


def test_unknown_parameter_key():
    g = BondGraph('x')
    with _raises(r"element 'mass' \(I\): unknown parameter 'mass'"):
        g.add('I', 'mass', mass=2.0)


def test_expression_with_an_undeclared_name_is_a_missing_parameter():
    g = BondGraph('x')
    g.add('I', 'mass', inertia='m_body')
    g.add('1', 'v')
    g.add('R', 'damper', r=1.0)
    g.connect('v', 'mass')
    g.connect('v', 'damper')
    with _raises(r"element 'mass': unknown name 'm_body' in inertia"):
        derive(g)


def test_duplicate_name():
    g = BondGraph('x')
    g.add('1', 'j')
    with _raises(r"element 'j': the name is already used"):
        g.add('0', 'j')


def test_bond_to_a_missing_element():
    g = BondGraph('x')
    g.add('1', 'j')
    with _raises(r"no element named 'ghost'"):
        g.connect('j', 'ghost')


def test_dangling_element():
    g = BondGraph('x')
    g.add('Se', 'src', effort=1.0)
    g.add('1', 'j')
    g.add('R', 'r', r=1.0)
    g.add('C', 'lonely', c=1.0)
    g.connect('src', 'j')
    g.connect('j', 'r')
    with _raises(r"element 'lonely' \(C\) has no bond \(dangling\)"):
        g.validate()


def test_dangling_junction():
    g = BondGraph('x')
    g.add('Se', 'src', effort=1.0)
    g.add('1', 'j')
    g.connect('src', 'j')
    with _raises(r"junction 'j' has fewer than two bonds"):
        g.validate()


def test_one_port_with_two_bonds():
    g = BondGraph('x')
    g.add('R', 'r', r=1.0)
    g.add('1', 'a')
    g.add('1', 'b')
    g.connect('a', 'r')
    g.connect('r', 'b')
    with _raises(r"element 'r' \(R\) is a one-port but has 2 bonds"):
        g.validate()


def test_transformer_needs_one_bond_in_and_one_out():
    g = BondGraph('x')
    g.add('TF', 'lever', modulus=2.0)
    g.add('1', 'a')
    g.add('1', 'b')
    g.connect('a', 'lever')
    g.connect('b', 'lever')
    with _raises(r"element 'lever' \(TF\) needs one bond in and one bond out"):
        g.validate()


def test_two_flow_sources_on_one_1_junction():
    g = BondGraph('x')
    g.add('Sf', 'pump_a', flow=1.0)
    g.add('Sf', 'pump_b', flow=2.0)
    g.add('1', 'pipe')
    g.add('R', 'valve', r=1.0)
    g.connect('pump_a', 'pipe')
    g.connect('pump_b', 'pipe')
    g.connect('pipe', 'valve')
    with _raises(r"1-junction 'pipe': two bonds impose its flow \(from 'pump_a' and "
                 r"'pump_b'\)"):
        assign_causality(g)


def test_two_effort_sources_on_one_0_junction():
    g = BondGraph('x')
    g.add('Se', 'battery_a', effort=1.0)
    g.add('Se', 'battery_b', effort=2.0)
    g.add('0', 'node')
    g.add('R', 'load', r=1.0)
    g.connect('battery_a', 'node')
    g.connect('battery_b', 'node')
    g.connect('node', 'load')
    with _raises(r"0-junction 'node': two bonds impose its effort"):
        assign_causality(g)


def test_derivative_causality_names_the_storage():
    # Two masses rigidly on one velocity junction: the second one cannot have integral causality.
    g = BondGraph('x')
    g.add('Se', 'force', effort=1.0)
    g.add('1', 'v')
    g.add('I', 'first', inertia=1.0)
    g.add('I', 'second', inertia=2.0)
    for head in ('first', 'second'):
        g.connect('v', head)
    g.connect('force', 'v')
    with _raises(r"I 'second' is forced into derivative causality by 'v'"):
        assign_causality(g)


def test_nonlinear_algebraic_loop_names_the_resistors():
    g = BondGraph('x')
    g.add('Sf', 'src', flow=1.0)
    g.add('0', 'node')
    g.add('R', 'diode_a', effort_law='f**3', flow_law='e**3')
    g.add('1', 'branch')
    g.add('R', 'diode_b', effort_law='f**3', flow_law='e**3')
    g.add('C', 'cap', c=1.0)
    g.add('0', 'out')
    g.add('R', 'drain', effort_law='sinh(f)', flow_law='asinh(e)')
    for tail, head in [('src', 'node'), ('node', 'diode_a'), ('node', 'branch'),
                       ('branch', 'diode_b'), ('branch', 'out'), ('out', 'cap'),
                       ('out', 'drain')]:
        g.connect(tail, head)
    with _raises(r'nonlinear algebraic loop through diode_a, diode_b'):
        derive(g)


def test_unparsable_expression():
    g = BondGraph('x')
    g.add('Se', 'src', effort='2 *')
    g.add('1', 'j')
    g.add('R', 'r', r=1.0)
    g.connect('src', 'j')
    g.connect('j', 'r')
    with _raises(r"element 'src': cannot parse effort '2 \*'"):
        derive(g)


def test_constant_transformer_cannot_depend_on_the_state():
    g = BondGraph('x')
    g.add('Se', 'src', effort=1.0)
    g.add('TF', 'lever', modulus='cos(theta)')
    g.add('1', 'shaft')
    g.add('I', 'rotor', inertia=1.0)
    g.add('Df', 'rate', integral='theta')
    for tail, head in [('src', 'lever'), ('lever', 'shaft'), ('shaft', 'rotor'),
                       ('shaft', 'rate')]:
        g.connect(tail, head)
    with _raises(r"element 'lever' \(TF\): modulus depends on the state; use MTF"):
        derive(g)


def run_equations(path):
    return subprocess.run([sys.executable, '-m', 'quad_bg_sim.cli.equations', '--graph',
                           str(path)], capture_output=True, text=True, timeout=120)


RANDOM_BYTES = bytes(random.Random(7).randrange(256) for _ in range(4096))


@pytest.mark.parametrize('content, reason', [
    (RANDOM_BYTES, 'not UTF-8 text'),
    (b'[' * 100_000, 'nested too deeply'),
    (b'elements: ' + b'{a: ' * 100_000, 'nested too deeply'),
    (b'name: x\nwhen: 2001-13-45\n', 'not valid YAML'),
])
def test_unreadable_graph_files_are_one_line_naming_the_file(tmp_path, content, reason):
    path = tmp_path / 'graph.yaml'
    path.write_bytes(content)
    with _raises(f'^{path}: .*{reason}') as e:
        load_graph(path)
    _one_line(e)
    result = run_equations(path)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    line, = result.stderr.splitlines()
    assert line.startswith(f'equations: error: {path}: ') and reason in line


def test_an_initial_value_that_is_not_a_number_is_named():
    doc = {'elements': {'c': {'kind': 'C', 'k': 1.0, 'initial': [1, 2]}, 'j': {'kind': '1'},
                        'r': {'kind': 'R', 'r': 1.0}},
           'bonds': [['c', 'j'], ['j', 'r']]}
    with _raises(r"^g.yaml: element 'c': initial \[1, 2\] is not a number$"):
        graph_from_dict(doc, 'g.yaml')
    doc['elements']['c']['initial'] = 0.0
    doc['states'] = {'x': {'rate': 'q_c', 'initial': {'a': 1}}}
    with _raises(r"^g.yaml: state 'x': initial \{'a': 1\} is not a number$"):
        graph_from_dict(doc, 'g.yaml')
