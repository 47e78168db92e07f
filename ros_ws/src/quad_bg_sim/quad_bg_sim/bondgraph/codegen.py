"""
Straight-line code for derived equations, generated once per model.

sympy's common-subexpression elimination turns the state rates, their Jacobian and every bond's
effort and flow into flat Python functions of floats (``math`` functions, no graph walk, no
sympy at run time). Arguments: ``t`` (float), ``y`` (states), ``u`` (inputs), ``P``
(parameters), each an ndarray or sequence of floats in the order of
:class:`~.equations.StateEquations`.
"""

from dataclasses import dataclass
import math
from typing import Callable, Sequence

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .equations import StateEquations, T


class _Printer(PythonCodePrinter):
    def _print_Symbol(self, expr):  # noqa: N802 (sympy printer hook)
        return self._names.get(expr, super()._print_Symbol(expr))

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


def generate_source(eqs: StateEquations, fname: str, exprs: Sequence[sp.Expr],
                    result: str = 'list') -> str:
    """
    Python source of ``def fname(t, y, u, P)`` returning the value of ``exprs``.

    :param result: ``'list'`` (a list of floats) or ``'array'`` (a numpy float array).
    """
    names, header = _argument_names(eqs)
    replacements, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols('_c'),
                                   optimizations='basic')
    printer = _printer(names)
    lines = [f'def {fname}(t, y, u, P):'] + header
    for tmp, expr in replacements:
        names[tmp] = str(tmp)
        lines.append(f'    {tmp} = {printer.doprint(expr)}')
    body = ', '.join(printer.doprint(sp.Float(r) if r.is_Number else r) for r in reduced)
    if result == 'array':
        lines.append(f'    return _array([{body}])')
    else:
        lines.append(f'    return [{body}]')
    return '\n'.join(lines) + '\n'


def _floats(values):
    # Python floats make the generated scalar code several times faster than numpy scalars.
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


def compile_source(source: str, fname: str) -> Callable:
    """Execute generated source and return the function it defines."""
    namespace = {'math': math, '_array': np.array, '_floats': _floats}
    exec(compile(source, f'<generated {fname}>', 'exec'), namespace)  # noqa: S102
    return namespace[fname]


@dataclass
class CompiledEquations:
    """
    Fast callables for one model.

    ``rhs(t, y, u, P)`` → ndarray (n,), the state rates; ``jac(t, y, u, P)`` → ndarray (n, n);
    ``bonds(t, y, u, P)`` → ndarray (2 m,): the efforts then the flows of the m bonds;
    ``energy(t, y, u, P)`` → [stored energy].
    """

    rhs: Callable
    jac: Callable
    bonds: Callable
    energy: Callable
    sources: dict[str, str]
    n_states: int
    n_bonds: int


def compile_equations(eqs: StateEquations) -> CompiledEquations:
    """Generate and compile the rate, Jacobian, bond-value and energy functions."""
    n = len(eqs.states)
    sym = eqs.symbols
    ys = [sym[s] for s in eqs.states]
    rhs_src = generate_source(eqs, 'rhs', eqs.rates, result='array')
    entries = []
    for i, rate in enumerate(eqs.rates):
        for j, y in enumerate(ys):
            if y in rate.free_symbols:
                d = sp.diff(rate, y)
                if d != 0:
                    entries.append((i * n + j, d))
    flat = np.array([k for k, _ in entries], dtype=np.intp)
    jac_values = compile_source(generate_source(eqs, '_jac_values', [d for _, d in entries]),
                                '_jac_values')

    def jac(t, y, u, P, _values=jac_values, _flat=flat, _n=n):
        out = np.zeros((_n, _n))
        out.flat[_flat] = _values(t, y, u, P)
        return out

    bonds_src = generate_source(eqs, 'bonds', eqs.efforts + eqs.flows, result='array')
    energy_src = generate_source(eqs, 'energy', [eqs.energy])
    return CompiledEquations(
        rhs=compile_source(rhs_src, 'rhs'), jac=jac, bonds=compile_source(bonds_src, 'bonds'),
        energy=compile_source(energy_src, 'energy'),
        sources={'rhs': rhs_src, 'bonds': bonds_src, 'energy': energy_src},
        n_states=n, n_bonds=len(eqs.graph.bonds))
