"""``equations``: print a model's derived state equations and draw its bond graph."""

import sys

from .common import check_writable, guarded, OneLineParser
from ..bondgraph.equations import derive
from ..bondgraph.export import equations_latex, equations_text, write_dot
from ..bondgraph.graph import BondGraphError
from ..bondgraph.loader import load_graph
from ..models import build_model, MODELS


def _parser() -> OneLineParser:
    p = OneLineParser(
        prog='equations', description='Derive and print the state equations of a bond graph.')
    src = p.add_mutually_exclusive_group()
    src.add_argument('--model', default='leg', choices=sorted(MODELS),
                     help='a thesis model (default: leg)')
    src.add_argument('--graph', metavar='FILE.yaml', help='a bond graph of your own, in YAML')
    p.add_argument('--latex', action='store_true', help='print LaTeX instead of text')
    p.add_argument('--dot', metavar='FILE',
                   help='write the causal graph as DOT (and render SVG/PNG if graphviz is there)')
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def body() -> int:
        if args.dot:
            check_writable(args.dot, '--dot')
        if args.graph:
            graph = load_graph(args.graph)
            try:
                eqs = derive(graph)
            except BondGraphError as exc:
                raise BondGraphError(f'{args.graph}: {exc}') from None
            except RecursionError:
                raise BondGraphError(f'{args.graph}: expressions nested too deeply to derive'
                                     ) from None
        else:
            eqs = derive(build_model(args.model).graph)
        sys.stdout.write(equations_latex(eqs) if args.latex else equations_text(eqs))
        if args.dot:
            for path in write_dot(eqs, args.dot):
                print(f'wrote {path}', file=sys.stderr)
        return 0

    return guarded('equations', body)


if __name__ == '__main__':
    sys.exit(main())
