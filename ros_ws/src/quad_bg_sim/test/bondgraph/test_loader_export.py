"""Declarative graphs (YAML) and the equation/graph exports."""

from pathlib import Path
import shutil

import pytest
import sympy as sp

from quad_bg_sim.bondgraph import BondGraph, BondGraphError
from quad_bg_sim.bondgraph.equations import derive
from quad_bg_sim.bondgraph.export import equations_latex, equations_text, to_dot, write_dot
from quad_bg_sim.bondgraph.loader import graph_from_dict, load_graph
from quad_bg_sim.models.legs import add_actuated_link
from quad_gait.config import config_path

LINK_YAML = config_path('graphs/actuated_link.yaml', 'quad_bg_sim')


def test_yaml_link_equals_the_python_built_link():
    from_yaml = derive(load_graph(LINK_YAML))
    g = BondGraph('python')
    for name, value in (('R_sh', 0.1), ('R_m', 0.1), ('mu', 0.7), ('I_m', 1.0), ('I_w', 5.0),
                        ('K_m', 1e8)):
        g.parameter(name, value)
    add_actuated_link(g, 'j', 'mu', 'K_m')
    from_api = derive(g)
    rename = {sp.Symbol(a, real=True): sp.Symbol(b, real=True) for a, b in [
        ('p_j_rotor_inertia', 'p_rotor_inertia'), ('p_j_link_inertia', 'p_link_inertia'),
        ('theta_j', 'theta'), ('i_j', 'i_m')]}
    assert len(from_api.rates) == len(from_yaml.rates) == 3
    for a, b in zip(from_api.rates, from_yaml.rates):
        assert sp.simplify(a.xreplace(rename) - b) == 0


def test_yaml_errors_name_the_file_and_the_key(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('elements: {a: {kind: Q}}\n')
    with pytest.raises(BondGraphError, match=r"bad.yaml: element 'a': unknown kind 'Q'"):
        load_graph(bad)
    bad.write_text('elements: [\n')
    with pytest.raises(BondGraphError, match=r'bad.yaml: not valid YAML at line'):
        load_graph(bad)
    with pytest.raises(BondGraphError, match=r'missing.yaml: cannot read'):
        load_graph(tmp_path / 'missing.yaml')


@pytest.mark.parametrize('doc, message', [
    ({'elements': {}}, "'elements' must be a non-empty mapping"),
    ({'elements': {'a': {'kind': 'R', 'r': 1}}, 'colour': 'red'}, "unknown key 'colour'"),
    ({'elements': {'a': {'r': 1}}}, "element 'a': needs a mapping with a 'kind'"),
    ({'elements': {'a': {'kind': 'R', 'r': 1}, 'j': {'kind': 1}}, 'bonds': [['a']]},
     r'bond #1: a bond is a pair'),
    ({'elements': {'a': {'kind': 'R', 'r': 1}}, 'bonds': [['a', 'ghost']]},
     "no element named 'ghost'"),
    ({'elements': {'a': {'kind': 'R', 'r': 1}}, 'parameters': {'k': 'stiff'}},
     "parameter 'k': value 'stiff' is not a number"),
    ({'elements': {'a': {'kind': 'R', 'r': 1}}}, r"element 'a' \(R\) has no bond"),
])
def test_bad_documents(doc, message):
    with pytest.raises(BondGraphError, match=message):
        graph_from_dict(doc, 'doc.yaml')


def test_junction_kinds_may_be_unquoted_numbers():
    g = graph_from_dict({'elements': {'src': {'kind': 'Se', 'effort': 1.0}, 'j': {'kind': 1},
                                      'r': {'kind': 'R', 'r': 2.0}},
                         'bonds': [['src', 'j'], ['j', 'r']]})
    assert g.elements['j'].kind == '1'


def test_text_and_latex_show_every_state():
    eqs = derive(load_graph(LINK_YAML))
    text = equations_text(eqs)
    latex = equations_latex(eqs)
    for state in eqs.states:
        assert f'd{state}/dt = ' in text
    assert latex.startswith('\\begin{align*}') and latex.count('&=') == len(eqs.states)
    assert 'algebraic loops solved symbolically: armature + shunt' in text


def test_dot_draws_every_element_and_bond_with_causal_strokes():
    eqs = derive(load_graph(LINK_YAML))
    dot = to_dot(eqs)
    for name in eqs.graph.elements:
        assert f'"{name}" [label=' in dot
    edges = [line for line in dot.splitlines() if '->' in line]
    assert len(edges) == len(eqs.graph.bonds)
    # Exactly one end of every bond carries the stroke.
    for line in edges:
        assert ('arrowhead=teelnormal' in line) != ('arrowtail=tee' in line)
    # The source sets the flow, so the effort is imposed on it: the stroke is at its (tail) end.
    source_edge = next(line for line in edges if line.strip().startswith('"source"'))
    assert 'arrowtail=tee' in source_edge


def test_write_dot_renders_where_graphviz_is_installed(tmp_path):
    eqs = derive(load_graph(LINK_YAML))
    written = write_dot(eqs, tmp_path / 'link.svg')
    assert written[0] == tmp_path / 'link.dot' and written[0].read_text().startswith('digraph')
    if shutil.which('dot'):
        assert written[1] == tmp_path / 'link.svg'
        assert '<svg' in Path(written[1]).read_text()
    else:
        assert len(written) == 1
