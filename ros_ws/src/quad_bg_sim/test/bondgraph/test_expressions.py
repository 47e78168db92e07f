"""The expression language: sympy's own results for legal text, one-line refusals for the rest."""

from pathlib import Path
import subprocess
import sys

import pytest
import sympy as sp
from sympy.parsing.sympy_parser import parse_expr, standard_transformations
import yaml

from quad_bg_sim.bondgraph import BondGraph, BondGraphError
from quad_bg_sim.bondgraph.equations import derive
from quad_bg_sim.bondgraph.expressions import (CONSTANTS, ExpressionError, FUNCTIONS,
                                               MAX_DEPTH, MAX_LENGTH, parse_expression,
                                               UnknownNameError)
from quad_bg_sim.bondgraph.loader import graph_from_dict, load_graph
from quad_bg_sim.models import build_model, MODELS

X, Y = sp.Symbol('x', real=True), sp.Symbol('y', real=True)
NAMES = {'x': X, 'y': Y}

LEGAL = ['1/2', '0.1', '1e-3', '2.5e3*x', '-2', '-x**-2', 'x**0.5', '.5', '+x', '2**-1',
         '3.14159265358979323846264', 'atan2(x, 1)', 'heaviside(x)', 'sign(x)*abs(x)',
         'min(1, x, 2.0)', 'max(x, y)', 'pi*x/180', 'log(x, 2)', '(1 + x)**(1/3)', 'exp(-x/y)',
         'sqrt(x**2 + y**2)', 'tanh(x) - asinh(y) + acosh(x) * atanh(y)', ' x ', '0x1f*x',
         'sin(x)**2 + cos(x)**2', 'tan(asin(x)) + acos(y) + atan(x) + sinh(y) + cosh(x)',
         '9**9**2', '2**4096']


def sympy_parse(text, names):
    """Parse as the engine did before it had a parser of its own (the reference)."""
    functions = {name: entry[0] for name, entry in FUNCTIONS.items()}
    global_dict = {'Integer': sp.Integer, 'Float': sp.Float, 'Rational': sp.Rational,
                   'Symbol': sp.Symbol, **functions, **CONSTANTS}
    return parse_expr(text, local_dict=dict(names), global_dict=global_dict,
                      transformations=standard_transformations)


@pytest.mark.parametrize('text', LEGAL)
def test_legal_text_gives_what_sympys_parser_gave(text):
    assert sp.srepr(parse_expression(text, NAMES)) == sp.srepr(sympy_parse(text, NAMES))


def test_every_expression_of_every_model_gives_what_sympys_parser_gave():
    count = 0
    for model in MODELS:
        g = build_model(model).graph
        names = [*g.parameters, *g.inputs, 't', 'q', 'e', 'f', *g.elements, *g.signal_states]
        names += [f'{k}_{e}' for e in g.elements for k in 'pq']
        names += [e.integral for e in g.elements.values() if e.integral]
        symbols = {n: sp.Symbol(n, real=True) for n in names}
        texts = [v for e in g.elements.values() for v in e.params.values() if isinstance(v, str)]
        for text in texts + [s.rate for s in g.signal_states.values()]:
            assert sp.srepr(parse_expression(text, symbols)) == \
                sp.srepr(sympy_parse(text, symbols)), text
            count += 1
    assert count > 500


def test_a_declared_name_hides_the_constant_and_unknown_names_are_named():
    p = sp.Symbol('pi', real=True)
    assert parse_expression('2*pi', {'pi': p}) == 2 * p
    with pytest.raises(UnknownNameError) as e:
        parse_expression('x + m_body', NAMES)
    assert e.value.name == 'm_body'


def wrap_close_index() -> int:
    """Where os._wrap_close, whose __init__ sees the globals of os, is among the classes."""
    return next(i for i, c in enumerate(object.__subclasses__()) if c.__name__ == '_wrap_close')


def marker_attacks(marker, index=None):
    shell = f'touch {marker}'
    index = wrap_close_index() if index is None else index
    return [
        # The attack on sympy's parser: attribute access down to os.system.
        f'Integer(1).__class__.__mro__[-1].__subclasses__()[{index}].__init__.__globals__'
        f"['system']('{shell}')",
        '[c for c in Integer(1).__class__.__mro__[-1].__subclasses__() if c.__name__ =='
        f" '_wrap_close'][0].__init__.__globals__['system']('{shell}')",
        f"__import__('os').system('{shell}')",
        f"(lambda: __import__('os').system('{shell}'))()",
        f"getattr(__import__('os'), 'system')('{shell}')",
        f"eval(\"__import__('os').system('{shell}')\")",
        f"exec(\"__import__('os').system('{shell}')\")",
        f"open('{marker}', 'w')",
        f"f'{{__import__(\"os\").system(\"{shell}\")}}'",
        f"[__import__('os').system('{shell}') for _ in (1,)]",
        f"(s := __import__('os')).system('{shell}')",
    ]


REFUSED = [
    ('x.__class__', "attribute access '.__class__' is not allowed"),
    ('pi.evalf', "attribute access '.evalf' is not allowed"),
    ('__builtins__', "name '__builtins__' is not allowed"),
    ('x[0]', 'subscripts'),
    ("'a string'", 'strings are not allowed'),
    ("f'{x}'", 'f-strings are not allowed'),
    ('lambda: 1', 'lambda is not allowed'),
    ('[x for x in (1, 2)]', 'comprehensions are not allowed'),
    ('(y := 2)', "assignments (':=') are not allowed"),
    ('sin(x=1)', "keyword argument 'x=' is not allowed"),
    ('max(*x)', 'starred arguments'),
    ('x < 1', 'comparisons are not allowed'),
    ('x and y', "'and' and 'or' are not allowed"),
    ('not x', "operator 'not' is not allowed"),
    ('x ^ 2', "operator '^' is not allowed (powers are **)"),
    ('x % 2', "operator '%' is not allowed"),
    ('x if y else 1', 'conditional expressions'),
    ('gamma(x)', "unknown function 'gamma'"),
    ('Integer(1)', "unknown function 'Integer'"),
    ('x(1)', "unknown function 'x'"),
    ('(x)(1)', "unknown function 'x'"),
    ('(x + 1)(2)', 'only the named functions may be called'),
    ('sin', "function 'sin' needs arguments"),
    ('atan2(x)', 'atan2() takes 2 arguments, got 1'),
    ('max()', 'max() takes at least 1 argument, got 0'),
    ('True', "'True' is not allowed"),
    ('1j', 'imaginary numbers are not allowed'),
    ('(x, y)', 'tuples are not allowed'),
    ('x +', 'invalid syntax'),
    ('x\n+ 1', 'invalid syntax'),
    ('x\x00', 'null bytes are not allowed'),
    ('', 'empty expression'),
    ('9**9**9**9', 'the power of two numbers is too large'),
    ('2**4097', 'the power of two numbers is too large'),
    ('(1/3)**100000', 'the power of two numbers is too large'),
    (' + '.join(['x'] * 5001), f'longer than {MAX_LENGTH} characters'),
    ('(' * 100_000 + 'x' + ')' * 100_000, f'longer than {MAX_LENGTH} characters'),
    ('(' * 300 + 'x' + ')' * 300, f'nested deeper than {MAX_DEPTH} levels'),
    ('-' * 5000 + 'x', f'nested deeper than {MAX_DEPTH} levels'),
    ('sin(' * 150 + 'x' + ')' * 150, f'nested deeper than {MAX_DEPTH} levels'),
]


@pytest.mark.parametrize('text, reason', REFUSED)
def test_text_outside_the_language_is_refused_naming_the_construct(text, reason):
    with pytest.raises(ExpressionError) as e:
        parse_expression(text, NAMES)
    assert reason in str(e.value)


def rc_document(law: str, where: str = 'resistor') -> dict:
    doc = {
        'name': 'rc', 'parameters': {'R': 2.0, 'C': 0.5},
        'elements': {'cap': {'kind': 'C', 'c': 'C', 'initial': 1.0}, 'loop': {'kind': '1'},
                     'resistor': {'kind': 'R', 'r': 'R'}, 'speed': {'kind': 'Df'}},
        'bonds': [['cap', 'loop'], ['loop', 'resistor'], ['loop', 'speed']],
        'states': {'x': {'rate': 'speed'}},
    }
    if where == 'state':
        doc['states']['x']['rate'] = law
    elif where == 'cap':
        doc['elements']['cap'] = {'kind': 'C', 'effort_law': law}
    else:
        doc['elements']['resistor'] = {'kind': 'R', 'flow_law': law}
    return doc


def rc_graph(law: str) -> BondGraph:
    g = BondGraph('rc')
    g.parameter('R', 2.0)
    g.add('C', 'cap', c=0.5, initial=1.0)
    g.add('1', 'loop')
    g.add('R', 'resistor', flow_law=law)
    g.connect('cap', 'loop')
    g.connect('loop', 'resistor')
    return g


def attacks(marker):
    return marker_attacks(marker) + [text for text, _ in REFUSED]


def test_the_attack_on_the_old_parser_is_a_real_one(tmp_path):
    # The reference parser (sympy's, as the engine used it) runs the shell command: the
    # marker test below would catch the old code.
    marker = tmp_path / 'owned'
    result = sympy_parse(marker_attacks(marker)[0], {})
    assert not isinstance(result, sp.Expr)     # the old code's 'is not an expression', after
    assert marker.exists()


@pytest.mark.parametrize('where', ['resistor', 'cap', 'state'])
def test_the_loader_refuses_every_attack_in_one_line(tmp_path, where):
    marker = tmp_path / 'owned'
    owner = "state 'x'" if where == 'state' else f"element '{where}'"
    for text in attacks(marker):
        with pytest.raises(BondGraphError) as e:
            graph_from_dict(rc_document(text, where), 'attack.yaml')
        message = str(e.value)
        assert '\n' not in message and len(message) < 300, message
        assert message.startswith(f'attack.yaml: {owner}: cannot parse'), message
        assert not marker.exists(), text


def test_the_python_api_refuses_every_attack_when_deriving(tmp_path):
    marker = tmp_path / 'owned'
    for text in attacks(marker):
        with pytest.raises(BondGraphError) as e:
            derive(rc_graph(text))
        message = str(e.value)
        assert '\n' not in message and len(message) < 300, message
        assert message.startswith("element 'resistor': cannot parse flow_law"), message
        assert not marker.exists(), text


def run_equations(path):
    return subprocess.run([sys.executable, '-m', 'quad_bg_sim.cli.equations', '--graph',
                           str(path)], capture_output=True, text=True, timeout=120)


def test_the_equations_command_refuses_an_attack_in_one_line(tmp_path):
    marker = tmp_path / 'owned'
    # The index of the equations command's own process: the old code ran this attack there.
    index = int(subprocess.run(
        [sys.executable, '-c', 'import quad_bg_sim.cli.equations, test_expressions as t;'
         ' print(t.wrap_close_index())'], capture_output=True, text=True, check=True,
        cwd=Path(__file__).parent, timeout=120).stdout)
    cases = marker_attacks(marker, index)[:3] + [
        '9**9**9**9', '(' * 100_000 + 'x' + ')' * 100_000, 'sin(' * 150 + 'x' + ')' * 150]
    for i, text in enumerate(cases):
        path = tmp_path / f'attack{i}.yaml'
        path.write_text(yaml.safe_dump(rc_document(text)))
        result = run_equations(path)
        assert result.returncode != 0 and result.stdout == ''
        assert 'Traceback' not in result.stderr
        line, = result.stderr.splitlines()
        assert line.startswith(f"equations: error: {path}: element 'resistor': cannot parse")
        assert not marker.exists(), text
        if i == 0:
            assert line.endswith(": attribute access '.__globals__' is not allowed"), line


def test_the_equations_command_names_the_file_for_an_undeclared_name(tmp_path):
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump(rc_document('e/R_missing')))
    result = run_equations(path)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert result.stderr == (f"equations: error: {path}: element 'resistor': unknown name"
                             " 'R_missing' in flow_law 'e/R_missing' (missing parameter?)\n")


def test_the_loader_refuses_a_law_that_is_not_text_or_a_number():
    doc = rc_document('e/R')
    doc['elements']['resistor']['flow_law'] = [[1, 2]] * 3
    with pytest.raises(BondGraphError, match=r"attack.yaml: element 'resistor': flow_law"
                                             r' \[\[1, 2\], .*\] is not a number'):
        graph_from_dict(doc, 'attack.yaml')


def test_a_legal_graph_still_loads_and_derives(tmp_path):
    path = tmp_path / 'rc.yaml'
    path.write_text(yaml.safe_dump(rc_document('e/R')))
    eqs = derive(load_graph(path))
    assert eqs.states == ['q_cap', 'x']
