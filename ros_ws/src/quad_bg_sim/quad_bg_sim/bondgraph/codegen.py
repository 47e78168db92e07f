"""
Straight-line code for derived equations, generated once per model.

* ``rhs``: sympy's common-subexpression elimination turns the state rates into a flat program of
  float operations (``math`` functions, no graph walk, no sympy at run time).
* ``jac``: the analytic Jacobian by forward-mode differentiation of that same program, line by
  line (each line's partial derivatives are small expressions), keeping only the non-zero
  entries. Differentiating the fully substituted rates instead grows with the square of the
  model and took minutes for the 3D quadruped.
* ``bonds``: every bond's effort and flow, from the causal definitions in dependency order
  (copies through junctions become aliases, not lines).

Arguments of every generated function: ``t`` (float), ``y`` (states), ``u`` (inputs), ``P``
(parameters), each an ndarray or sequence of floats in the order of
:class:`~.equations.StateEquations`. Generated sources are cached on disk (see
:func:`cache_dir`), keyed by the graph's structure, so a model is generated once per machine.
An entry is used only when it is the user's own file (:mod:`.cache`), names the structure it was
generated for, matches the sha256 stored with it and, parsed, contains nothing but what the
printer writes (:func:`check_generated`); otherwise it is regenerated, with one line on stderr.

This module only generates and compiles the Python programs; :mod:`.native` compiles the same
programs to C (:func:`.native.kernel_for`), and nothing here steps or loads a kernel.
"""

import ast
import builtins
from dataclasses import dataclass
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from . import cache
from .equations import derive, equation_layout, StateEquations, T
from .graph import BondGraph

# Bump when the generated code or the entry format changes, so old cache entries are not used.
CODE_VERSION = 5


class _Printer(PythonCodePrinter):
    def _print_Symbol(self, expr):  # noqa: N802 (sympy printer hook)
        return self._names.get(expr, super()._print_Symbol(expr))

    def _print_DiracDelta(self, expr):  # noqa: N802
        # Only ever met as the derivative of a switch (heaviside): zero almost everywhere.
        return '0.0'

    def _print_Derivative_sign(self, args, orders):  # noqa: N802
        # d sign(x)/dx = 2 δ(x): zero almost everywhere, as for heaviside above.
        return '0.0'

    def _print_sign(self, expr):  # noqa: N802
        a = self._print(expr.args[0])
        return f'(0.0 if {a} == 0 else math.copysign(1.0, {a}))'


def _printer(names: dict[sp.Symbol, str]) -> _Printer:
    printer = _Printer({'fully_qualified_modules': True, 'standard': 'python3'})
    printer._names = names
    return printer


def _argument_names(eqs: StateEquations) -> tuple[dict[sp.Symbol, str], list[str]]:
    sym = eqs.symbols
    names = {T: 't'}
    header = []
    for vec, group in (('y', eqs.states), ('u', eqs.inputs), ('P', eqs.parameters)):
        locals_ = [f'_{vec}{i}' for i in range(len(group))]
        for name, local in zip(group, locals_):
            names[sym[name]] = local
        if locals_:
            trailing = ',' if len(locals_) == 1 else ''
            header.append(f"    {', '.join(locals_)}{trailing} = _floats({vec})")
    return names, header


def _program(eqs: StateEquations, fname: str, lines: Sequence[tuple[sp.Symbol, sp.Expr]],
             outputs: Sequence[sp.Expr], result: str) -> str:
    names, header = _argument_names(eqs)
    printer = _printer(names)
    out = [f'def {fname}(t, y, u, P):'] + header
    for tmp, expr in lines:
        names.setdefault(tmp, str(tmp))
        out.append(f'    {names[tmp]} = {printer.doprint(expr)}')
    body = ', '.join(printer.doprint(sp.Float(r) if r.is_Number else r) for r in outputs)
    out.append(f'    return _array([{body}])' if result == 'array' else f'    return [{body}]')
    return '\n'.join(out) + '\n'


def generate_source(eqs: StateEquations, fname: str, exprs: Sequence[sp.Expr],
                    result: str = 'list') -> str:
    """
    Python source of ``def fname(t, y, u, P)`` returning the value of ``exprs``.

    :param result: ``'list'`` (a list of floats) or ``'array'`` (a numpy float array).
    """
    lines, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols('_c', real=True),
                            optimizations='basic')
    return _program(eqs, fname, lines, reduced, result)


def _rhs_and_jacobian(eqs: StateEquations) -> tuple[str, str, list[int]]:
    """Rate program by CSE and its forward-mode derivative; the Jacobian's flat indices."""
    n = len(eqs.states)
    sym = eqs.symbols
    lines, reduced = sp.cse(list(eqs.rates), symbols=sp.numbered_symbols('_c', real=True),
                            optimizations='basic')
    rhs = _program(eqs, 'rhs', lines, reduced, 'array')
    grad: dict[sp.Symbol, dict[int, sp.Expr]] = {
        sym[s]: {j: sp.Integer(1)} for j, s in enumerate(eqs.states)}

    def gradient(expr: sp.Expr) -> dict[int, sp.Expr]:
        out: dict[int, sp.Expr] = {}
        for s in expr.free_symbols:
            gs = grad.get(s)
            if not gs:
                continue
            d = sp.diff(expr, s)
            if d == 0:
                continue
            for j, v in gs.items():
                out[j] = out.get(j, sp.Integer(0)) + d * v
        return out

    jac_lines: list[tuple[sp.Symbol, sp.Expr]] = []
    for tmp, expr in lines:
        jac_lines.append((tmp, expr))
        named = {}
        for j, v in gradient(expr).items():
            if v.is_Number or v.is_Symbol:
                named[j] = v
            else:
                d_tmp = sp.Symbol(f'_d{tmp}_{j}', real=True)
                jac_lines.append((d_tmp, v))
                named[j] = d_tmp
        grad[tmp] = named
    flat, values = [], []
    for i, out in enumerate(reduced):
        for j, v in sorted(gradient(out).items()):
            flat.append(i * n + j)
            values.append(v)
    return rhs, _program(eqs, '_jac_values', jac_lines, values, 'list'), flat


def _bond_program(eqs: StateEquations) -> str:
    """All bond values from the causal definitions in dependency order, copies aliased."""
    alias: dict[sp.Symbol, sp.Expr] = {}
    lines = []
    for var, definition in eqs.sequence:
        expr = definition.xreplace(alias)
        if expr.is_Symbol or expr.is_Number or (-expr).is_Symbol:
            alias[var] = expr
        else:
            lines.append((var, expr))
    n = len(eqs.graph.bonds)
    outputs = [sp.Symbol(f'{k}{i}', real=True) for k in 'ef' for i in range(n)]
    return _program(eqs, 'bonds', lines, [v.xreplace(alias) for v in outputs], 'array')


def _floats(values):
    # Python floats make the generated scalar code several times faster than numpy scalars.
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


class GeneratedCodeError(ValueError):
    """Source that is not a program the generator writes (a tampered cache entry)."""


_HELPERS = {'_array', '_floats', 'abs', 'min', 'max'}
_BUILTINS = {'abs': abs, 'min': min, 'max': max}
_ARGUMENTS = ('t', 'y', 'u', 'P')
_RESERVED = _HELPERS | {'math'} | set(dir(builtins))
_BINARY = {ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow}
_UNARY = {ast.USub, ast.UAdd, ast.Not}
_COMPARISONS = {ast.Eq, ast.NotEq, ast.Lt, ast.LtE, ast.Gt, ast.GtE}


def check_generated(tree: ast.Module, fname: str) -> None:
    """
    Check that ``tree`` is a program the generator writes, before it is executed.

    One ``def fname(t, y, u, P)`` of assignments to local names and returns, whose expressions
    are numbers, names it defines, arithmetic, comparisons, conditional expressions, list and
    tuple displays and calls of ``math.<function>`` and the namespace's helpers.

    :raises GeneratedCodeError: naming the first construct outside that.
    """
    def refuse(node: ast.AST, what: str) -> GeneratedCodeError:
        text = ast.unparse(node) if isinstance(node, (ast.expr, ast.stmt)) else ''
        return GeneratedCodeError(f'{what} {text[:60]!r}' if text else what)

    if len(tree.body) != 1 or not isinstance(tree.body[0], ast.FunctionDef):
        raise GeneratedCodeError('not a single function definition')
    function = tree.body[0]
    args = function.args
    if (function.name != fname or function.decorator_list or function.returns
            or args.posonlyargs or args.vararg or args.kwonlyargs or args.kwarg
            or args.defaults or tuple(a.arg for a in args.args) != _ARGUMENTS
            or any(a.annotation for a in args.args)):
        raise GeneratedCodeError(f'not the signature def {fname}(t, y, u, P)')
    defined = set(_ARGUMENTS)
    for statement in function.body:
        if isinstance(statement, ast.Assign) and len(statement.targets) == 1:
            target = statement.targets[0]
            names = target.elts if isinstance(target, ast.Tuple) else [target]
            for name in names:
                if not isinstance(name, ast.Name):
                    raise refuse(statement, 'assignment to something other than a name:')
                if name.id in _RESERVED or name.id.startswith('__') or name.id in _ARGUMENTS:
                    raise refuse(statement, 'assignment to a reserved name:')
            _check_generated_expression(statement.value, defined, refuse)
            defined.update(name.id for name in names)
        elif isinstance(statement, ast.Return) and statement.value is not None:
            _check_generated_expression(statement.value, defined, refuse)
        else:
            raise refuse(statement, 'unexpected statement')


def _check_generated_expression(expression: ast.expr, defined: set[str], refuse) -> None:
    # By node type, without ast.walk: the check runs at every warm start (quad3d's Jacobian
    # has some 60 000 nodes). Names of called helpers and of math are checked at their call or
    # attribute and never visited as values, so a helper cannot be passed around.
    stack = [expression]
    while stack:
        node = stack.pop()
        kind = type(node)
        if kind is ast.BinOp:
            if type(node.op) not in _BINARY:
                raise refuse(node, f'operator {type(node.op).__name__} in')
            stack.append(node.left)
            stack.append(node.right)
        elif kind is ast.Name:
            if node.id not in defined:
                raise refuse(node, 'undefined name')
        elif kind is ast.Constant:
            if type(node.value) not in (int, float):
                raise refuse(node, 'constant')
        elif kind is ast.UnaryOp:
            if type(node.op) not in _UNARY:
                raise refuse(node, f'operator {type(node.op).__name__} in')
            stack.append(node.operand)
        elif kind is ast.Call:
            func = node.func
            if type(func) is ast.Name:
                if func.id not in _HELPERS or func.id in defined:
                    raise refuse(node, 'call of')
            elif not _is_math(func):
                raise refuse(node, 'call of')
            if node.keywords:
                raise refuse(node, 'call with keywords:')
            stack.extend(node.args)     # a starred argument is refused as a construct
        elif kind is ast.Attribute:
            if not _is_math(node):
                raise refuse(node, 'attribute access')
        elif kind is ast.IfExp:
            stack.extend((node.test, node.body, node.orelse))
        elif kind is ast.Compare:
            if any(type(op) not in _COMPARISONS for op in node.ops):
                raise refuse(node, 'comparison')
            stack.append(node.left)
            stack.extend(node.comparators)
        elif kind is ast.BoolOp:
            stack.extend(node.values)
        elif kind is ast.Tuple or kind is ast.List:
            stack.extend(node.elts)
        else:
            raise refuse(node, 'construct')


def _is_math(node: ast.expr) -> bool:
    return (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and node.value.id == 'math' and not node.attr.startswith('_')
            and hasattr(math, node.attr))


def compile_source(source: str, fname: str) -> Callable:
    """
    Check generated source (:func:`check_generated`), execute it and return its function.

    :raises GeneratedCodeError: the source is not a program the generator writes.
    """
    try:
        tree = ast.parse(source, f'<generated {fname}>')
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        raise GeneratedCodeError(f'not valid Python ({type(exc).__name__})') from None
    check_generated(tree, fname)
    namespace = {'__builtins__': dict(_BUILTINS), 'math': math, '_array': np.array,
                 '_floats': _floats}
    exec(compile(tree, f'<generated {fname}>', 'exec'), namespace)  # noqa: S102
    return namespace[fname]


def cache_dir() -> Path | None:
    """
    Where generated code is cached: ``$QUAD_BG_SIM_CACHE``, else ``~/.cache/quad_bg_sim``.

    Setting ``QUAD_BG_SIM_CACHE`` to an empty string disables the cache. The directory is
    created private (0700); one that another user owns or others may write is not used (a
    private temporary directory is, with one line on stderr): see :mod:`.cache`.
    """
    return cache.cache_dir()


def structure_key(g: BondGraph) -> str:
    """Hash of everything the generated code depends on (not the parameter values)."""
    doc = {
        'version': CODE_VERSION,
        'elements': [(e.kind, e.name, sorted((k, str(v)) for k, v in e.params.items()))
                     for e in g.elements.values()],
        'bonds': [(b.tail, b.head) for b in g.bonds],
        'states': [(s.name, s.rate) for s in g.signal_states.values()],
        'integrals': [(e.name, e.integral) for e in g.elements.values() if e.integral],
        'inputs': list(g.inputs),
        'parameters': list(g.parameters),
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:24]


@dataclass
class CompiledEquations:
    """
    Fast callables for one model.

    ``rhs(t, y, u, P)`` → ndarray (n,), the state rates; ``jac(t, y, u, P)`` → ndarray (n, n);
    ``bonds(t, y, u, P)`` → ndarray (2 m,): the efforts then the flows of the m bonds;
    ``energy(t, y, u, P)`` → [stored energy]. ``programs`` holds the generated sources and
    ``flat``, the Jacobian's non-zero flat indices; with ``stem`` (the cache file name: model
    name and structure key) and ``cache_folder`` (the code cache they were read from or written
    to, None without one) it is what :func:`.native.kernel_for` compiles to C.
    """

    rhs: Callable
    jac: Callable
    bonds: Callable
    energy: Callable
    sources: dict[str, str]
    n_states: int
    n_bonds: int
    programs: dict
    stem: str
    cache_folder: Path | None


def _generate(eqs: StateEquations) -> dict:
    rhs, jac, flat = _rhs_and_jacobian(eqs)
    return {'rhs': rhs, 'jac': jac, 'flat': flat, 'bonds': _bond_program(eqs),
            'energy': generate_source(eqs, 'energy', [eqs.energy])}


def _stem(graph: BondGraph) -> str:
    return f'{graph.name}-{structure_key(graph)}'


_CODE_KEYS = ('rhs', 'jac', 'flat', 'bonds', 'energy')
_SOURCES = {'rhs': 'rhs', 'jac': '_jac_values', 'bonds': 'bonds', 'energy': 'energy'}


def _code_hash(code: dict) -> str:
    payload = json.dumps({k: code[k] for k in _CODE_KEYS}, sort_keys=True)
    return cache.sha256(payload.encode())


def _entry_problem(entry: object, stem: str) -> str | None:
    if not isinstance(entry, dict) or any(k not in entry for k in _CODE_KEYS + ('key', 'sha256')):
        return 'incomplete entry'
    if entry['key'] != stem:
        return 'generated for another structure'
    if not all(isinstance(entry[k], str) for k in _SOURCES) or not isinstance(
            entry['flat'], list) or not all(type(i) is int for i in entry['flat']):
        return 'malformed entry'
    if entry['sha256'] != _code_hash(entry):
        return 'content does not match its sha256'
    return None


def _read_entry(path: Path, stem: str) -> dict | None:
    """Return the code of a trusted, intact cache entry; None (after one line) for any other."""
    if not os.path.lexists(path):
        return None
    problem = cache.file_problem(path)
    if problem is None:
        try:
            entry = json.loads(path.read_text(encoding='utf-8'))
        except (OSError, ValueError):
            problem = 'not valid JSON'
        else:
            problem = _entry_problem(entry, stem)
    if problem is not None:
        cache.warn(f'code cache entry {path} rejected ({problem}); regenerating')
        return None
    return {k: entry[k] for k in _CODE_KEYS}


def _write_entry(path: Path, stem: str, code: dict) -> None:
    entry = {**{k: code[k] for k in _CODE_KEYS}, 'key': stem, 'sha256': _code_hash(code)}
    try:
        cache.write_private(path, json.dumps(entry).encode())
    except OSError:
        pass  # an unwritable cache only costs the generation time next run


def _functions(code: dict) -> dict[str, Callable]:
    return {k: compile_source(code[k], fname) for k, fname in _SOURCES.items()}


def compile_equations(eqs: StateEquations) -> CompiledEquations:
    """Generate (or load from the cache) and compile the model's functions."""
    return _compile(eqs.graph, lambda: eqs, len(eqs.states))


def compile_graph(graph: BondGraph) -> CompiledEquations:
    """
    :func:`compile_equations` of ``derive(graph)``, deriving only when the cache has no entry.

    A cache entry is keyed by the graph's structure, so the equations it was generated from are
    the ones :func:`~.equations.derive` would give now; a warm start skips the derivation
    (about a second for the quadruped). The vector order is :func:`~.equations.equation_layout`.

    :raises BondGraphError: when deriving, for any problem of the graph.
    """
    layout = equation_layout(graph)
    return _compile(graph, lambda: derive(graph), len(layout.states))


def _compile(graph: BondGraph, equations: Callable[[], StateEquations],
             n: int) -> CompiledEquations:
    stem = _stem(graph)      # the structure's hash, once
    folder = cache_dir()
    path = folder / f'{stem}.json' if folder else None
    code = _read_entry(path, stem) if path is not None else None
    functions = None
    if code is not None:
        try:
            functions = _functions(code)
        except GeneratedCodeError as exc:
            cache.warn(f'code cache entry {path} rejected (unsafe generated code: {exc});'
                       ' regenerating')
            code = None
    if code is None:
        code = _generate(equations())
        functions = _functions(code)     # the generator's own code passes the same check
        if path is not None:
            _write_entry(path, stem, code)
    jac_values = functions['jac']
    flat = np.array(code['flat'], dtype=np.intp)

    def jac(t, y, u, P, _values=jac_values, _flat=flat, _n=n):
        out = np.zeros((_n, _n))
        out.flat[_flat] = _values(t, y, u, P)
        return out

    return CompiledEquations(
        rhs=functions['rhs'], jac=jac, bonds=functions['bonds'], energy=functions['energy'],
        sources={k: code[k] for k in ('rhs', 'jac', 'bonds', 'energy')},
        n_states=n, n_bonds=len(graph.bonds), programs=code, stem=stem, cache_folder=folder)
