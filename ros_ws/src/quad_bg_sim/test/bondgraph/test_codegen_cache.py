"""The code cache: keyed by structure, a warm start skips the derivation, damage regenerates."""

import json
import os
import re
import stat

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
    cold = codegen.compile_graph(graph)
    assert len(list(cache.glob('motor-*.json'))) == 1

    def no_derive(_graph):
        raise AssertionError('derived although the cache holds the code')

    monkeypatch.setattr(codegen, 'derive', no_derive)
    warm = codegen.compile_graph(textbook.dc_motor())
    assert warm.sources == cold.sources
    P = np.array([graph.parameters[p] for p in equation_layout(graph).parameters])
    y, u = np.array([0.1, -0.2, 0.3]), np.array([12.0])
    np.testing.assert_array_equal(warm.rhs(0.0, y, u, P), cold.rhs(0.0, y, u, P))


def test_another_structure_is_another_entry(textbook, cache):
    codegen.compile_graph(textbook.mass_spring_damper())
    codegen.compile_graph(textbook.mass_spring_damper(m=7.0))  # values: same key
    assert len(list(cache.glob('msd-*.json'))) == 1
    changed = textbook.mass_spring_damper()
    changed.add('R', 'extra', r='b')
    changed.connect('v', 'extra')
    codegen.compile_graph(changed)
    assert len(list(cache.glob('msd-*.json'))) == 2


def test_a_damaged_entry_is_regenerated(textbook, cache):
    first = codegen.compile_graph(textbook.rc())
    entry, = cache.glob('rc-*.json')
    entry.write_text('{"rhs": ')
    again = codegen.compile_graph(textbook.rc())
    assert again.sources == first.sources
    assert entry.read_text().startswith('{"rhs": "def rhs')


def test_no_cache_derives_every_time(textbook, monkeypatch):
    monkeypatch.setenv('QUAD_BG_SIM_CACHE', '')
    calls = []
    real = codegen.derive
    monkeypatch.setattr(codegen, 'derive', lambda g: calls.append(g) or real(g))
    codegen.compile_graph(textbook.rc())
    codegen.compile_graph(textbook.rc())
    assert len(calls) == 2


def warning_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines()
            if line.startswith('quad_bg_sim:')]


def no_derivation(monkeypatch):
    def no_derive(_graph):
        raise AssertionError('derived although the cache holds the code')
    monkeypatch.setattr(codegen, 'derive', no_derive)


def test_entries_are_private_files_in_a_private_directory(textbook, cache):
    codegen.compile_graph(textbook.rc())
    entry, = cache.glob('rc-*.json')
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    assert stat.S_IMODE(entry.stat().st_mode) == 0o600
    stored = json.loads(entry.read_text())
    assert stored['key'] == entry.stem and len(stored['sha256']) == 64


def untrusted_directory(folder, how):
    folder.mkdir()
    if how == 'others may write':
        folder.chmod(0o777)
        return 'writable by group or others (mode 0777)'
    if os.geteuid() != 0:
        pytest.skip('giving a directory to another user needs root')
    os.chown(folder, 65534, 65534)
    return f'owned by uid 65534, not {os.geteuid()}'


@pytest.mark.parametrize('how', ['others may write', 'another owner'])
def test_an_untrusted_directory_is_not_used(textbook, cache, capsys, monkeypatch, how):
    reason = untrusted_directory(cache, how)
    cold = codegen.compile_graph(textbook.rc())
    assert warning_lines(capsys) == [f'quad_bg_sim: code cache {cache} is not used ({reason});'
                                     ' using a private temporary cache']
    assert list(cache.iterdir()) == []
    no_derivation(monkeypatch)   # the private temporary cache serves the rest of the process
    warm = codegen.compile_graph(textbook.rc())
    assert warm.sources == cold.sources and warning_lines(capsys) == []


MARKER_RHS = ('def rhs(t, y, u, P):\n'
              "    _c0 = open({marker!r}, 'w').write('owned')\n"
              '    return _array([0.0])\n')


def tamper(entry, marker, rehash):
    stored = json.loads(entry.read_text())
    stored['rhs'] = MARKER_RHS.format(marker=str(marker))
    if rehash:   # one who knows the format: the hash matches, the code check must refuse it
        stored['sha256'] = codegen._code_hash(stored)
    entry.write_text(json.dumps(stored))


@pytest.mark.parametrize('rehash, reason', [
    (False, 'content does not match its sha256'),
    (True, "unsafe generated code: call of \"open('"),
])
def test_a_tampered_entry_is_not_executed_and_is_regenerated(textbook, cache, capsys, tmp_path,
                                                             rehash, reason):
    first = codegen.compile_graph(textbook.rc())
    entry, = cache.glob('rc-*.json')
    marker = tmp_path / 'owned'
    tamper(entry, marker, rehash)
    capsys.readouterr()
    again = codegen.compile_graph(textbook.rc())
    again.rhs(0.0, [1.0], [], [2.0, 0.5])
    assert not marker.exists()
    line, = warning_lines(capsys)
    assert line.startswith(f'quad_bg_sim: code cache entry {entry} rejected ({reason}')
    assert line.endswith('; regenerating')
    assert again.sources == first.sources
    assert json.loads(entry.read_text())['rhs'] == first.sources['rhs']


def test_an_entry_of_another_structure_is_regenerated(textbook, cache, capsys):
    codegen.compile_graph(textbook.rc())
    codegen.compile_graph(textbook.rl())
    rc_entry, = cache.glob('rc-*.json')
    rl_entry, = cache.glob('rl-*.json')
    rc_entry.write_bytes(rl_entry.read_bytes())
    capsys.readouterr()
    again = codegen.compile_graph(textbook.rc())
    assert warning_lines(capsys) == [f'quad_bg_sim: code cache entry {rc_entry} rejected'
                                     ' (generated for another structure); regenerating']
    assert again.n_states == 1


@pytest.mark.parametrize('how', ['others may write', 'another owner', 'a symbolic link'])
def test_an_untrusted_entry_file_is_regenerated(textbook, cache, capsys, monkeypatch, tmp_path,
                                                how):
    codegen.compile_graph(textbook.rc())
    entry, = cache.glob('rc-*.json')
    if how == 'others may write':
        entry.chmod(0o666)
        reason = 'writable by group or others (mode 0666)'
    elif how == 'another owner':
        if os.geteuid() != 0:
            pytest.skip('giving a file to another user needs root')
        os.chown(entry, 65534, 65534)
        reason = f'owned by uid 65534, not {os.geteuid()}'
    else:
        elsewhere = tmp_path / 'elsewhere.json'
        entry.replace(elsewhere)
        entry.symlink_to(elsewhere)
        reason = 'a symbolic link'
    capsys.readouterr()
    calls = []
    real = codegen.derive
    monkeypatch.setattr(codegen, 'derive', lambda g: calls.append(g) or real(g))
    codegen.compile_graph(textbook.rc())
    assert len(calls) == 1
    assert warning_lines(capsys) == [f'quad_bg_sim: code cache entry {entry} rejected'
                                     f' ({reason}); regenerating']
    assert codegen.cache.file_problem(entry) is None


HOSTILE = [
    ('import os\ndef rhs(t, y, u, P):\n    return [0.0]\n', 'not a single function definition'),
    ('def rhs(t, y, u, P):\n    import os\n    return [0.0]\n', 'unexpected statement'),
    ('def rhs(t, y, u, P, x=open):\n    return [0.0]\n', 'not the signature'),
    ('@print\ndef rhs(t, y, u, P):\n    return [0.0]\n', 'not the signature'),
    ('def other(t, y, u, P):\n    return [0.0]\n', 'not the signature'),
    ('def rhs(t, y, u, P):\n    return [os.system("x")]\n', 'call of'),
    ('def rhs(t, y, u, P):\n    return [math.__loader__]\n', 'attribute access'),
    ('def rhs(t, y, u, P):\n    return [y.__class__]\n', 'attribute access'),
    ('def rhs(t, y, u, P):\n    return [__import__("os")]\n', 'call of'),
    ('def rhs(t, y, u, P):\n    return [eval("1")]\n', 'call of'),
    ('def rhs(t, y, u, P):\n    return [open]\n', 'undefined name'),
    ('def rhs(t, y, u, P):\n    return [_floats]\n', 'undefined name'),
    ('def rhs(t, y, u, P):\n    return [math]\n', 'undefined name'),
    ('def rhs(t, y, u, P):\n    return [y[0]]\n', 'construct'),
    ('def rhs(t, y, u, P):\n    return [(lambda: 1)()]\n', 'call of'),
    ('def rhs(t, y, u, P):\n    return ["text"]\n', 'constant'),
    ('def rhs(t, y, u, P):\n    return [min(*y)]\n', 'construct'),
    ('def rhs(t, y, u, P):\n    abs = 1.0\n    return [abs]\n', 'reserved name'),
    ('def rhs(t, y, u, P):\n    y.x = 1.0\n    return [0.0]\n', 'other than a name'),
    ('def rhs(t, y, u, P):\n    for x in y:\n        pass\n    return [0.0]\n', 'unexpected'),
    ('def rhs(t, y, u, P):\n    return [[x for x in y]]\n', 'construct'),
    ('def rhs(t, y, u, P):\n    return [x := 1]\n', 'construct'),
    ('def rhs(t, y, u, P):\n    return [1 // 2]\n', 'operator FloorDiv in'),
    ('def rhs(t, y, u, P)\n', 'not valid Python'),
]


@pytest.mark.parametrize('source, reason', HOSTILE)
def test_the_code_check_refuses_what_the_generator_never_writes(source, reason):
    with pytest.raises(codegen.GeneratedCodeError, match=re.escape(reason)):
        codegen.compile_source(source, 'rhs')


def test_generated_code_runs_without_the_builtins(textbook, cache):
    code = codegen.compile_graph(textbook.dc_motor())
    assert set(code.rhs.__globals__['__builtins__']) == {'abs', 'min', 'max'}
