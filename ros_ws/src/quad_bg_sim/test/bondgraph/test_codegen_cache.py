"""The code cache: keyed by structure, a warm start skips the derivation, damage regenerates."""

import numpy as np
import pytest

from quad_bg_sim.bondgraph import codegen
from quad_bg_sim.bondgraph.equations import derive, equation_layout


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / 'cache'
    monkeypatch.setenv('QUAD_BG_SIM_CACHE', str(folder))
    return folder


def test_layout_is_the_order_derive_gives(textbook):
    for graph in (textbook.dc_motor(), textbook.mass_spring_damper(), textbook.oscillator()):
        layout, eqs = equation_layout(graph), derive(graph)
        assert (layout.states, layout.state_kinds, layout.initial, layout.inputs,
                layout.parameters) == (eqs.states, eqs.state_kinds, eqs.initial, eqs.inputs,
                                       eqs.parameters)


def test_a_warm_cache_skips_the_derivation(textbook, cache, monkeypatch):
    graph = textbook.dc_motor()
    cold = codegen.compile_graph(graph, native=False)
    assert len(list(cache.glob('motor-*.json'))) == 1

    def no_derive(_graph):
        raise AssertionError('derived although the cache holds the code')

    monkeypatch.setattr(codegen, 'derive', no_derive)
    warm = codegen.compile_graph(textbook.dc_motor(), native=False)
    assert warm.sources == cold.sources
    P = np.array([graph.parameters[p] for p in equation_layout(graph).parameters])
    y, u = np.array([0.1, -0.2, 0.3]), np.array([12.0])
    np.testing.assert_array_equal(warm.rhs(0.0, y, u, P), cold.rhs(0.0, y, u, P))


def test_another_structure_is_another_entry(textbook, cache):
    codegen.compile_graph(textbook.mass_spring_damper(), native=False)
    codegen.compile_graph(textbook.mass_spring_damper(m=7.0), native=False)  # values: same key
    assert len(list(cache.glob('msd-*.json'))) == 1
    changed = textbook.mass_spring_damper()
    changed.add('R', 'extra', r='b')
    changed.connect('v', 'extra')
    codegen.compile_graph(changed, native=False)
    assert len(list(cache.glob('msd-*.json'))) == 2


def test_a_damaged_entry_is_regenerated(textbook, cache):
    first = codegen.compile_graph(textbook.rc(), native=False)
    entry, = cache.glob('rc-*.json')
    entry.write_text('{"rhs": ')
    again = codegen.compile_graph(textbook.rc(), native=False)
    assert again.sources == first.sources
    assert entry.read_text().startswith('{"rhs": "def rhs')


def test_no_cache_derives_every_time(textbook, monkeypatch):
    monkeypatch.setenv('QUAD_BG_SIM_CACHE', '')
    calls = []
    real = codegen.derive
    monkeypatch.setattr(codegen, 'derive', lambda g: calls.append(g) or real(g))
    codegen.compile_graph(textbook.rc(), native=False)
    codegen.compile_graph(textbook.rc(), native=False)
    assert len(calls) == 2
