"""A tiny, safe compiler for the arithmetic expressions of scenario files.

A modem's bit error rate may depend on the distance ``m`` between sender and
receiver (``"1e-6 + 2e-8*m"``), as in the original simulator's ``errorRateExpr``.
Scenario files come from users, so the text is never handed to ``eval`` as is: it
is parsed with :mod:`ast`, every node is checked against a short whitelist, and
only then compiled, once, into an ordinary Python function that the channel
simulator can call for every frame at the cost of a function call.
"""

from __future__ import annotations

import ast
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType

#: The functions an expression may call, by the names it calls them with.
FUNCTIONS: Mapping[str, Callable[..., float]] = MappingProxyType(
    {
        "exp": math.exp,
        "log": math.log,
        "log10": math.log10,
        "sqrt": math.sqrt,
        "min": min,
        "max": max,
        "abs": abs,
    }
)

_BINARY_OPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)
_UNARY_OPS = (ast.USub, ast.UAdd)

#: What the whitelist allows, for error messages.
_USE = "use numbers, the variables, + - * / **, parentheses and " + ", ".join(FUNCTIONS)

#: Longest accepted expression text: far more than a bit error rate model needs.
MAX_LENGTH = 500
#: Deepest accepted syntax tree. The checks and the compiler recurse once or more per
#: level, and 500 characters of unary minuses (``----...1``) are 500 levels: past
#: Python's recursion limit. A model like ``1e-6 + 2e-8*m + 3e-10*m**2`` is 5 deep, and
#: a sum of 40 terms about 40.
MAX_DEPTH = 50

#: Names the compiled function uses for float() and math.pow. They cannot clash with
#: a user's names: names outside the whitelist are rejected before compiling.
_TO_FLOAT = "_to_float_"
_POW = "_pow_"


def compile_expr(text: str, variables: Sequence[str] = ("m",)) -> Callable[..., float]:
    """Compile ``text`` into a function of ``variables`` (positional, in that order).

    Raises ``ValueError`` naming the first construct that is not allowed. The
    function returns a float; it may raise ``ArithmeticError`` or ``ValueError`` for
    arguments outside the expression's domain (``log(m)`` at ``m = 0``), which the
    caller checks at load time by evaluating it at sample points.
    """
    if not isinstance(text, str) or not text.strip():
        raise ValueError("an expression must be a non-empty string")
    if len(text) > MAX_LENGTH:
        # Also bounds the nesting depth, so checking and compiling cannot recurse deeply.
        raise ValueError(f"an expression must be at most {MAX_LENGTH} characters")
    names = tuple(variables)
    for name in names:
        if not name.isidentifier() or name in FUNCTIONS or name.startswith("_"):
            raise ValueError(f"{name!r} cannot be a variable name")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"invalid expression syntax at column {exc.offset}: {exc.msg}") from None
    except RecursionError:  # the parser's own limit, in case it comes before ours
        raise ValueError(f"an expression must be at most {MAX_DEPTH} levels deep") from None
    _check_depth(tree.body)
    _check(tree.body, names)
    return _to_function(_floats_only(tree.body), names)


def _check_depth(body: ast.expr) -> None:
    """Raise ``ValueError`` if the tree is deeper than :data:`MAX_DEPTH` (without recursing)."""
    level: list[ast.AST] = [body]
    for depth in range(MAX_DEPTH + 1):
        # Expressions only: an operator or a name's context is not a level of nesting.
        level = [
            child
            for node in level
            for child in ast.iter_child_nodes(node)
            if isinstance(child, ast.expr)
        ]
        if not level:
            return
        if depth == MAX_DEPTH:
            break
    raise ValueError(
        f"an expression must be at most {MAX_DEPTH} levels deep (operators, calls and "
        f"parentheses nested inside each other)"
    )


def _check(node: ast.expr, variables: tuple[str, ...]) -> None:
    """Raise ``ValueError`` unless ``node`` and its children are whitelisted.

    Recursive rather than :func:`ast.walk` because a name's meaning depends on where
    it stands: a function name is allowed only as the target of a call.
    """
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ValueError(f"constant {node.value!r} is not allowed: only numbers are")
        if isinstance(node.value, int) and abs(node.value) > sys.float_info.max:
            # The compiled function computes in floats, which cannot hold it.
            raise ValueError(
                f"constant of {len(str(abs(node.value)))} digits is too large: numbers "
                f"must be below {sys.float_info.max:.3g}"
            )
    elif isinstance(node, ast.Name):
        if node.id not in variables:
            hint = " (a function must be called)" if node.id in FUNCTIONS else ""
            raise ValueError(
                f"unknown name {node.id!r}{hint}: variables are {', '.join(variables)}, "
                f"functions are {', '.join(FUNCTIONS)}"
            )
    elif isinstance(node, ast.BinOp):
        if not isinstance(node.op, _BINARY_OPS):
            raise ValueError(f"the operator in {ast.unparse(node)!r} is not allowed; {_USE}")
        _check(node.left, variables)
        _check(node.right, variables)
    elif isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, _UNARY_OPS):
            raise ValueError(f"the operator in {ast.unparse(node)!r} is not allowed; {_USE}")
        _check(node.operand, variables)
    elif isinstance(node, ast.Call):
        _check_call(node)
        for arg in node.args:
            _check(arg, variables)
    else:
        raise ValueError(f"{_describe(node)} is not allowed in an expression; {_USE}")


def _check_call(node: ast.Call) -> None:
    """Allow only ``f(args)`` with ``f`` a whitelisted function name."""
    if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
        raise ValueError(
            f"calling {ast.unparse(node.func)!r} is not allowed; "
            f"functions are {', '.join(FUNCTIONS)}"
        )
    if node.keywords or any(isinstance(arg, ast.Starred) for arg in node.args):
        raise ValueError(f"{node.func.id}() takes plain positional arguments only")
    if not node.args:
        raise ValueError(f"{node.func.id}() needs at least one argument")


def _describe(node: ast.AST) -> str:
    """A user-facing name for a rejected construct (``attribute access (.system)``)."""
    if isinstance(node, ast.Attribute):
        return f"attribute access (.{node.attr})"
    if isinstance(node, ast.Lambda):
        return "lambda"
    if isinstance(node, ast.Subscript):
        return "indexing"
    if isinstance(node, (ast.Compare, ast.BoolOp)):
        return "comparison or boolean logic"
    return f"{type(node).__name__} {ast.unparse(node)!r}"


def _floats_only(body: ast.expr) -> ast.expr:
    """Make the arithmetic float arithmetic: integer constants to floats, ``**`` to ``math.pow``.

    Integer ``**`` is exact and unbounded (``9**9**9`` would compute for minutes),
    and Python's float ``**`` turns ``(-1)**0.5`` into a complex number. ``math.pow``
    on floats raises ``OverflowError`` or ``ValueError`` instead, which the load-time
    check reports.
    """

    class _ToFloat(ast.NodeTransformer):
        def visit_Constant(self, node: ast.Constant) -> ast.Constant:
            if not isinstance(node.value, (int, float)):
                return node  # unreachable after _check, which allows numbers only
            return ast.copy_location(ast.Constant(float(node.value)), node)

        def visit_BinOp(self, node: ast.BinOp) -> ast.expr:
            self.generic_visit(node)
            if not isinstance(node.op, ast.Pow):
                return node
            power = ast.Call(
                func=ast.Name(id=_POW, ctx=ast.Load()), args=[node.left, node.right], keywords=[]
            )
            return ast.copy_location(power, node)

    result: ast.expr = _ToFloat().visit(body)
    return result


def _to_function(body: ast.expr, variables: tuple[str, ...]) -> Callable[..., float]:
    """Compile ``lambda <variables>: float(<body>)`` with no builtins in reach."""
    arguments = ast.arguments(
        posonlyargs=[],
        args=[ast.arg(arg=name) for name in variables],
        kwonlyargs=[],
        kw_defaults=[],
        defaults=[],
    )
    call = ast.Call(func=ast.Name(id=_TO_FLOAT, ctx=ast.Load()), args=[body], keywords=[])
    tree = ast.fix_missing_locations(ast.Expression(body=ast.Lambda(args=arguments, body=call)))
    namespace: dict[str, object] = {
        "__builtins__": {},
        _TO_FLOAT: float,
        _POW: math.pow,
        **FUNCTIONS,
    }
    function: Callable[..., float] = eval(compile(tree, "<expression>", "eval"), namespace)
    return function
