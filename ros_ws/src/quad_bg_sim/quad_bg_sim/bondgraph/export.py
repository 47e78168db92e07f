"""
Show a derived model: state equations as text or LaTeX, the graph as Graphviz DOT.

In the drawing every bond is a half arrow in the direction of positive power, with its causal
stroke (a bar) at the end where effort is imposed on the element, as in the textbooks.
"""

from pathlib import Path
import shutil
import subprocess

import sympy as sp

from .equations import StateEquations

_SHAPES = {'0': 'circle', '1': 'circle'}


def _subscripted(names: list[str]) -> dict[sp.Symbol, str]:
    out = {}
    for name in names:
        head, _, tail = name.partition('_')
        tail = tail.replace('_', r'\_')
        out[sp.Symbol(name, real=True)] = f'{head}_{{\\mathrm{{{tail}}}}}' if tail else head
    return out


def equations_text(eqs: StateEquations) -> str:
    """Format the state equations and what they are made of as plain text."""
    g = eqs.graph
    lines = [f'model {g.name}: {len(g.elements)} elements, {len(g.bonds)} bonds, '
             f'{len(eqs.states)} states']
    if g.description:
        lines.append(g.description)
    lines.append('')
    kinds = zip(eqs.states, eqs.state_kinds)
    lines.append('states: ' + ', '.join(f'{s} ({k})' for s, k in kinds))
    lines.append('inputs: ' + (', '.join(eqs.inputs) or 'none'))
    lines.append('parameters: ' + ', '.join(f'{p} = {g.parameters[p]:g}'
                                            for p in eqs.parameters))
    if eqs.loops:
        lines.append('algebraic loops solved symbolically: ' + '; '.join(
            ' + '.join(loop) for loop in eqs.loops))
    lines.append('')
    for name, rate in zip(eqs.states, eqs.rates):
        lines.append(f'd{name}/dt = {sp.sstr(rate)}')
    lines.append('')
    lines.append(f'stored energy H = {sp.sstr(eqs.energy)}')
    return '\n'.join(lines) + '\n'


def equations_latex(eqs: StateEquations) -> str:
    """Format the state equations as a LaTeX ``align*`` environment."""
    names = _subscripted(eqs.states + eqs.inputs + eqs.parameters)
    rows = []
    for name, rate in zip(eqs.states, eqs.rates):
        lhs = names[sp.Symbol(name, real=True)]
        rows.append(rf'\dot{{{lhs}}} &= {sp.latex(rate, symbol_names=names)}')
    return '\\begin{align*}\n' + ' \\\\\n'.join(rows) + '\n\\end{align*}\n'


def to_dot(eqs: StateEquations) -> str:
    """Draw the causally assigned graph in Graphviz DOT."""
    g = eqs.graph
    lines = [f'digraph "{g.name}" {{', '  graph [rankdir=LR, fontsize=10];',
             '  node [shape=plaintext, fontsize=10];', '  edge [arrowsize=0.7];']
    for el in g.elements.values():
        label = el.kind if el.kind in ('0', '1') else f'{el.kind}: {el.name}'
        shape = _SHAPES.get(el.kind, 'plaintext')
        lines.append(f'  "{el.name}" [label="{label}", shape={shape}];')
    for bond in g.bonds:
        # The stroke sits at the end that receives effort: the head when the tail sets it.
        stroke_at_head = eqs.causality.effort_by[bond.index] == 'tail'
        head = 'teelnormal' if stroke_at_head else 'lnormal'
        tail = 'none' if stroke_at_head else 'tee'
        lines.append(f'  "{bond.tail}" -> "{bond.head}" [dir=both, arrowhead={head},'
                     f' arrowtail={tail}, label="{bond.index}", fontsize=8];')
    lines.append('}')
    return '\n'.join(lines) + '\n'


def write_dot(eqs: StateEquations, path: str | Path) -> list[Path]:
    """
    Write the DOT drawing and, where Graphviz' ``dot`` is installed, render it.

    ``path`` ending in ``.svg`` or ``.png`` writes the ``.dot`` beside it and renders that
    format; any other ending writes DOT there and renders an ``.svg`` beside it.
    :return: the files written.
    """
    path = Path(path)
    fmt = path.suffix[1:] if path.suffix in ('.svg', '.png') else 'svg'
    dot_path = path.with_suffix('.dot') if path.suffix in ('.svg', '.png') else path
    dot_path.parent.mkdir(parents=True, exist_ok=True)
    dot_path.write_text(to_dot(eqs))
    written = [dot_path]
    exe = shutil.which('dot')
    if exe:
        image = dot_path.with_suffix(f'.{fmt}')
        subprocess.run([exe, f'-T{fmt}', str(dot_path), '-o', str(image)], check=True,
                       capture_output=True)
        written.append(image)
    return written
