"""
The expression language of parameters, constitutive laws and signal-state rates.

A small arithmetic subset of Python's syntax, read with :mod:`ast` and evaluated node by node
into sympy (nothing is ever passed to ``eval``): numbers (integer and decimal literals), the
names the caller declares, unary ``+`` and ``-``, binary ``+ - * / **``, parentheses, the
constant ``pi`` and calls of the functions of :data:`FUNCTIONS` with positional arguments.
Everything else (attributes, subscripts, strings, comparisons, lambdas, keywords, unknown
functions, ...) is refused with an :class:`ExpressionError` that names the construct.

The input is bounded: at most :data:`MAX_LENGTH` characters, :data:`MAX_DEPTH` levels of
nesting, and a power of two numbers may not produce an exact number of more than
:data:`MAX_POWER_BITS` bits (``9**9**9`` would take the memory of the machine).

The sympy objects are those sympy's own parser made of the same text: an integer literal is an
``Integer`` (so ``1/2`` is ``Rational(1, 2)``), a decimal literal a ``Float`` of its text, and
the operators are sympy's.
"""

import ast
import math
from typing import Mapping

import sympy as sp

MAX_LENGTH = 10_000
MAX_DEPTH = 100
MAX_POWER_BITS = 4096

# name -> (sympy function, fewest arguments, most arguments or None for any number)
FUNCTIONS: dict[str, tuple[object, int, int | None]] = {
    'sin': (sp.sin, 1, 1), 'cos': (sp.cos, 1, 1), 'tan': (sp.tan, 1, 1),
    'asin': (sp.asin, 1, 1), 'acos': (sp.acos, 1, 1), 'atan': (sp.atan, 1, 1),
    'atan2': (sp.atan2, 2, 2), 'sinh': (sp.sinh, 1, 1), 'cosh': (sp.cosh, 1, 1),
    'tanh': (sp.tanh, 1, 1), 'asinh': (sp.asinh, 1, 1), 'acosh': (sp.acosh, 1, 1),
    'atanh': (sp.atanh, 1, 1), 'exp': (sp.exp, 1, 1), 'log': (sp.log, 1, 2),
    'sqrt': (sp.sqrt, 1, 1), 'abs': (sp.Abs, 1, 1), 'sign': (sp.sign, 1, 1),
    'heaviside': (sp.Heaviside, 1, 2), 'min': (sp.Min, 1, None), 'max': (sp.Max, 1, None),
}
CONSTANTS: dict[str, sp.Expr] = {'pi': sp.pi}

_OPERATORS = {ast.Add: '+', ast.Sub: '-', ast.Mult: '*', ast.Div: '/', ast.Pow: '**'}
_REFUSED_OPERATORS = {ast.Mod: '%', ast.FloorDiv: '//', ast.MatMult: '@', ast.BitXor: '^',
                      ast.BitAnd: '&', ast.BitOr: '|', ast.LShift: '<<', ast.RShift: '>>'}
_REFUSED = {
    ast.Subscript: "subscripts ('[...]') are not allowed",
    ast.Lambda: 'lambda is not allowed',
    ast.ListComp: 'comprehensions are not allowed',
    ast.SetComp: 'comprehensions are not allowed',
    ast.DictComp: 'comprehensions are not allowed',
    ast.GeneratorExp: 'comprehensions are not allowed',
    ast.JoinedStr: 'f-strings are not allowed',
    ast.FormattedValue: 'f-strings are not allowed',
    ast.Compare: 'comparisons are not allowed',
    ast.BoolOp: "'and' and 'or' are not allowed",
    ast.NamedExpr: "assignments (':=') are not allowed",
    ast.IfExp: "conditional expressions ('if ... else') are not allowed",
    ast.Starred: "starred arguments ('*') are not allowed",
    ast.Tuple: 'tuples are not allowed',
    ast.List: 'lists are not allowed',
    ast.Set: 'sets are not allowed',
    ast.Dict: 'dictionaries are not allowed',
    ast.Await: "'await' is not allowed",
    ast.Yield: "'yield' is not allowed",
    ast.YieldFrom: "'yield' is not allowed",
    ast.Slice: "subscripts ('[...]') are not allowed",
}


class ExpressionError(ValueError):
    """Text outside the expression language; the message names the construct."""


class UnknownNameError(ExpressionError):
    """A name that is neither declared nor a constant."""

    def __init__(self, name: str) -> None:
        super().__init__(f"unknown name '{name}'")
        self.name = name


def quote(text: str, limit: int = 60) -> str:
    """Shorten ``text`` for a one-line message: at most ``limit`` characters, no line breaks."""
    shown = text if len(text) <= limit else text[:limit - 3] + '...'
    return ''.join(c if c.isprintable() else repr(c)[1:-1] for c in shown)


def check_expression(text: str) -> None:
    """
    Check that ``text`` is an expression of the language in any names (they are not resolved).

    :raises ExpressionError: naming the first construct outside the language, or too large.
    """
    parse_expression(text, _AnyName())


class _AnyName(Mapping):
    """Every name a symbol, except the functions' and constants' names."""

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name not in FUNCTIONS and name not in CONSTANTS

    def __getitem__(self, name: str) -> sp.Symbol:
        if name not in self:
            raise KeyError(name)
        return sp.Symbol(name, real=True)

    def __iter__(self):
        return iter(())

    def __len__(self) -> int:
        return 0


def _syntax(text: str) -> ast.Expression:
    """Parse ``text`` and check that it stays inside the language (names are not resolved)."""
    if not isinstance(text, str):
        raise ExpressionError(f'{type(text).__name__} is not an expression')
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f'longer than {MAX_LENGTH} characters')
    source = text.strip()
    if not source:
        raise ExpressionError('empty expression')
    if '\x00' in source:
        raise ExpressionError('null bytes are not allowed')
    try:
        tree = ast.parse(source, mode='eval')
    except SyntaxError as exc:
        where = f' at column {exc.offset}' if exc.offset else ''
        if 'too many nested' in str(exc.msg):
            raise ExpressionError(f'nested deeper than {MAX_DEPTH} levels') from None
        raise ExpressionError(f'invalid syntax{where}') from None
    except (ValueError, RecursionError, MemoryError):   # the parser's stack exhausted
        raise ExpressionError(f'nested deeper than {MAX_DEPTH} levels') from None
    _check_depth(tree)
    for node in ast.walk(tree.body):    # the most telling refusal first: an attribute
        if isinstance(node, ast.Attribute):
            raise ExpressionError(f"attribute access '.{quote(node.attr)}' is not allowed")
    for node in ast.walk(tree.body):
        _check_node(node)
    return tree


def _check_depth(tree: ast.AST) -> None:
    stack = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ExpressionError(f'nested deeper than {MAX_DEPTH} levels')
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))


def _check_node(node: ast.AST) -> None:
    if isinstance(node, (ast.expr_context, ast.operator, ast.unaryop)):
        return
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool) or value is None or value is Ellipsis:
            raise ExpressionError(f"'{value}' is not allowed")
        if isinstance(value, (str, bytes)):
            raise ExpressionError('strings are not allowed')
        if isinstance(value, complex):
            raise ExpressionError('imaginary numbers are not allowed')
        return
    if isinstance(node, ast.Name):
        if node.id.startswith('__'):
            raise ExpressionError(f"name '{quote(node.id)}' is not allowed")
        return
    if isinstance(node, ast.Attribute):
        raise ExpressionError(f"attribute access '.{quote(node.attr)}' is not allowed")
    if isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, (ast.UAdd, ast.USub)):
            symbol = 'not' if isinstance(node.op, ast.Not) else '~'
            raise ExpressionError(f"operator '{symbol}' is not allowed")
        return
    if isinstance(node, ast.BinOp):
        if type(node.op) not in _OPERATORS:
            symbol = _REFUSED_OPERATORS.get(type(node.op), type(node.op).__name__)
            hint = ' (powers are **)' if symbol == '^' else ''
            raise ExpressionError(f"operator '{symbol}' is not allowed{hint}")
        return
    if isinstance(node, ast.Call):
        _check_call(node)
        return
    reason = _REFUSED.get(type(node), f"'{type(node).__name__}' is not allowed")
    raise ExpressionError(reason)


def _check_call(node: ast.Call) -> None:
    if not isinstance(node.func, ast.Name):
        if isinstance(node.func, ast.Attribute):
            raise ExpressionError(f"attribute access '.{quote(node.func.attr)}' is not allowed")
        raise ExpressionError('only the named functions may be called')
    name = node.func.id
    if name.startswith('__'):
        raise ExpressionError(f"name '{quote(name)}' is not allowed")
    if name not in FUNCTIONS:
        raise ExpressionError(f"unknown function '{quote(name)}'"
                              f" (valid: {', '.join(sorted(FUNCTIONS))})")
    if node.keywords:
        keyword = node.keywords[0].arg
        shown = f"'{keyword}='" if keyword else "'**'"
        raise ExpressionError(f'keyword argument {shown} is not allowed')
    if any(isinstance(a, ast.Starred) for a in node.args):
        raise ExpressionError(_REFUSED[ast.Starred])
    _, fewest, most = FUNCTIONS[name]
    count = len(node.args)
    if count < fewest or (most is not None and count > most):
        wanted = str(fewest) if fewest == most else (
            f'at least {fewest}' if most is None else f'{fewest} or {most}')
        noun = 'argument' if wanted.split()[-1] == '1' else 'arguments'
        raise ExpressionError(f'{name}() takes {wanted} {noun}, got {count}')


def parse_expression(text: str, names: Mapping[str, sp.Expr]) -> sp.Expr:
    """
    Read ``text`` as a sympy expression in the declared ``names``.

    :param names: every name the expression may use, mapped to its symbol (or expression);
        a declared name hides a constant of the same name.
    :raises UnknownNameError: a name that is not declared.
    :raises ExpressionError: text outside the language, or too large.
    """
    tree = _syntax(text)
    source = text.strip()
    try:
        result = _Evaluator(source, names).visit(tree.body)
    except RecursionError:
        raise ExpressionError(f'nested deeper than {MAX_DEPTH} levels') from None
    if not isinstance(result, sp.Expr):
        raise ExpressionError('not an expression')
    return result


class _Evaluator:
    def __init__(self, source: str, names: Mapping[str, sp.Expr]) -> None:
        self.source = source
        self.names = names

    def visit(self, node: ast.AST) -> sp.Expr:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, int):
                return sp.Integer(node.value)
            # sympy's parser makes a Float of the literal's text (its precision included).
            return sp.Float(ast.get_source_segment(self.source, node))
        if isinstance(node, ast.Name):
            return self._name(node.id)
        if isinstance(node, ast.UnaryOp):
            operand = self.visit(node.operand)
            return -operand if isinstance(node.op, ast.USub) else +operand
        if isinstance(node, ast.BinOp):
            left, right = self.visit(node.left), self.visit(node.right)
            op = type(node.op)
            if op is ast.Add:
                return left + right
            if op is ast.Sub:
                return left - right
            if op is ast.Mult:
                return left * right
            if op is ast.Div:
                return left / right
            _check_power(left, right)
            return left ** right
        if isinstance(node, ast.Call):
            name = node.func.id
            if name in self.names:
                raise ExpressionError(f"'{quote(name)}' is a declared name, not a function")
            function = FUNCTIONS[name][0]
            return function(*(self.visit(a) for a in node.args))
        raise ExpressionError(f"'{type(node).__name__}' is not allowed")  # checked before

    def _name(self, name: str) -> sp.Expr:
        if name in self.names:
            return self.names[name]
        if name in CONSTANTS:
            return CONSTANTS[name]
        if name in FUNCTIONS:
            raise ExpressionError(f"function '{name}' needs arguments: {name}(...)")
        raise UnknownNameError(name)


def _check_power(base: sp.Expr, exponent: sp.Expr) -> None:
    """Refuse an exact power whose result would have more than MAX_POWER_BITS bits."""
    if not (isinstance(base, sp.Rational) and isinstance(exponent, sp.Rational)):
        return
    if base in (0, 1, -1):
        return
    bits = max(math.log2(abs(base.p)), math.log2(base.q))    # of the result, per unit power
    if bits * abs(float(exponent)) > MAX_POWER_BITS:
        raise ExpressionError(f'the power of two numbers is too large (more than'
                              f' {MAX_POWER_BITS} bits)')
