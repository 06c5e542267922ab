"""Expressions of ``t`` from scenario files, parsed without ever executing them.

A scenario is data that people share, so an expression such as ``"0.1*sin(w*t)"`` is read with Python's
:mod:`ast` (which only parses) and the sympy expression is built node by node from a whitelist; nothing
is evaluated, imported or called along the way. Allowed:

* numbers (``2``, ``0.5``, ``1e-3``), the variable ``t``, the declared parameters, ``pi`` and ``e``;
* ``+ - * / **``, unary minus and plus, parentheses;
* calls of :data:`FUNCTIONS` (``sin``, ``cos``, ``tan``, ``asin``, ``acos``, ``atan``, ``atan2``,
  ``sinh``, ``cosh``, ``tanh``, ``exp``, ``log``, ``sqrt``, ``abs``, ``min``, ``max``, ``sign``, ...)
  with positional arguments.

Everything else (attribute access, other names, strings, subscripts, comparisons, lambdas,
comprehensions, keyword arguments ...) is refused with one line naming the token and its position.
"""

from __future__ import annotations

import ast
import keyword
import math
import re
import warnings

from ..errors import InputError

__all__ = ["FUNCTIONS", "CONSTANTS", "MAX_LENGTH", "MAX_CALL_DEPTH", "parse_expression", "check_parameter_name"]

#: Function name -> (sympy attribute, number of arguments).
FUNCTIONS: dict[str, tuple[str, int]] = {
    "sin": ("sin", 1),
    "cos": ("cos", 1),
    "tan": ("tan", 1),
    "asin": ("asin", 1),
    "acos": ("acos", 1),
    "atan": ("atan", 1),
    "atan2": ("atan2", 2),
    "sinh": ("sinh", 1),
    "cosh": ("cosh", 1),
    "tanh": ("tanh", 1),
    "exp": ("exp", 1),
    "log": ("log", 1),
    "sqrt": ("sqrt", 1),
    "abs": ("Abs", 1),
    "sign": ("sign", 1),
    "min": ("Min", 2),
    "max": ("Max", 2),
}
CONSTANTS = ("pi", "e")
#: Longer expressions are refused (a path is a formula, not a program; this also bounds parse time).
MAX_LENGTH = 2000
_MAX_DEPTH = 60
#: Function calls nested deeper are refused: m'' of a composition of k functions has O(k^2) terms, and
#: building it takes seconds from about 16 (sin(sin(...)) 58 deep took minutes).
MAX_CALL_DEPTH = 12
#: A chain of one family (a + b - c + ..., a * b / c * ...) is flat: its length is not nesting.
_FAMILY = {ast.Add: "sum", ast.Sub: "sum", ast.Mult: "product", ast.Div: "product"}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_OPS = {ast.Add: "Add", ast.Sub: "Sub", ast.Mult: "Mul", ast.Div: "Div", ast.Pow: "Pow"}
_OP_TEXT = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.Pow: "**",
    ast.Mod: "%",
    ast.FloorDiv: "//",
    ast.MatMult: "@",
    ast.BitAnd: "&",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.LShift: "<<",
    ast.RShift: ">>",
}
#: Numeric versions of FUNCTIONS: constant sub-expressions are folded in floating point, so that a literal such
#: as ``9**9**9**9`` overflows at once instead of making sympy build an integer with millions of digits.
_FLOAT_FUNCTIONS = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "asin": math.asin,
    "acos": math.acos,
    "atan": math.atan,
    "atan2": math.atan2,
    "sinh": math.sinh,
    "cosh": math.cosh,
    "tanh": math.tanh,
    "exp": math.exp,
    "log": math.log,
    "sqrt": math.sqrt,
    "abs": abs,
    "sign": lambda x: math.copysign(1.0, x) if x else 0.0,
    "min": min,
    "max": max,
}
_FLOAT_OPS = {
    ast.Add: float.__add__,
    ast.Sub: float.__sub__,
    ast.Mult: float.__mul__,
    ast.Div: float.__truediv__,
    ast.Pow: math.pow,
}
_ALLOWED = f"numbers, t, parameters, {', '.join(CONSTANTS)}, + - * / **, parentheses and the functions " + ", ".join(
    FUNCTIONS
)


def check_parameter_name(name: object, where: str) -> str:
    """A parameter name must be a plain identifier that is not ``t``, a constant, a function or a keyword."""
    if (
        not isinstance(name, str)
        or not _NAME.match(name)
        or keyword.iskeyword(name)
        or name.startswith("__")
        or name in ("t", *CONSTANTS)
        or name in FUNCTIONS
    ):
        raise InputError(
            f"{where} name {name!r} is not allowed: use a plain identifier such as 'w' or 'amp' "
            f"(not t, {', '.join(CONSTANTS)}, a function name, a keyword or a dunder name)"
        )
    return name


def _refuse(where: str, text: str, node: ast.AST, what: str) -> InputError:
    col = getattr(node, "col_offset", 0)
    end = getattr(node, "end_col_offset", None) or col + 1
    token = text[col:end] if text[col:end] else what
    return InputError(
        f"{where}: {what} {token!r} at position {col + 1} is not allowed in an expression; allowed: {_ALLOWED}"
    )


def parse_expression(text: object, symbols: dict, *, where: str):
    """The sympy expression of ``text`` over ``symbols`` (name -> sympy object, e.g. ``{"t": t, "w": 0.6}``).

    Raises :class:`~unimarch.errors.InputError` with one line naming the offending token and its
    1-based position; never executes any part of ``text``.
    """
    text, tree = _syntax_tree(text, where)
    builder = _Builder(text, symbols, where)
    try:
        return builder.sym(builder.build(tree.body, 0))
    except InputError:
        raise
    except RecursionError:
        raise InputError(f"{where} is nested too deeply") from None
    except (OverflowError, ZeroDivisionError, ValueError, TypeError) as exc:
        raise InputError(f"{where} cannot be used as an expression of t: {text[:60]!r} ({exc})") from None


def _syntax_tree(text: object, where: str) -> tuple[str, ast.Expression]:
    """``text`` stripped and its syntax tree (parsed by :mod:`ast`, never compiled or run)."""
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"{where} must be an expression of t (a string); got {text!r}")
    if len(text) > MAX_LENGTH:
        raise InputError(f"{where} is {len(text)} characters long; an expression may have at most {MAX_LENGTH}")
    text = text.strip()
    try:
        with warnings.catch_warnings():  # e.g. "invalid decimal literal" for 1e3if: the SyntaxError follows
            warnings.simplefilter("ignore", SyntaxWarning)
            tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        pos = f" at position {exc.offset}" if exc.offset else ""
        raise InputError(f"{where} is not a valid expression{pos}: {text!r} ({exc.msg})") from None
    except (ValueError, RecursionError, MemoryError):
        raise InputError(f"{where} is not a valid expression: {text[:60]!r}") from None
    return text, tree


class _Builder:
    """The sympy expression of a whitelisted syntax tree; constant subtrees are folded as floats."""

    constants = {"pi": math.pi, "e": math.e}

    def __init__(self, text: str, symbols: dict, where: str) -> None:
        import sympy

        self.sympy, self.text, self.symbols, self.where = sympy, text, symbols, where

    def sym(self, value):
        """A folded constant as sympy: exact integers stay integers (cleaner derivatives)."""
        if isinstance(value, float):
            if value.is_integer() and abs(value) < 2**53:
                return self.sympy.Integer(int(value))
            return self.sympy.Float(value)
        return value

    def fold(self, node, fn, *args) -> float:
        try:
            value = float(fn(*args))
        except (OverflowError, ZeroDivisionError, ValueError) as exc:
            raise InputError(
                f"{self.where}: the constant {ast.get_source_segment(self.text, node)!r} at position "
                f"{node.col_offset + 1} cannot be evaluated ({exc})"
            ) from None
        if not math.isfinite(value):
            raise InputError(
                f"{self.where}: the constant {ast.get_source_segment(self.text, node)!r} at position "
                f"{node.col_offset + 1} is not finite"
            )
        return value

    def build(self, node: ast.AST, depth: int, calls: int = 0):
        where, text = self.where, self.text
        if depth > _MAX_DEPTH:
            raise InputError(f"{where} is nested more than {_MAX_DEPTH} levels deep")
        if calls > MAX_CALL_DEPTH:
            raise InputError(
                f"{where} nests function calls more than {MAX_CALL_DEPTH} deep (at position "
                f"{node.col_offset + 1}); its second derivative would be too large to build: "
                "write the path with fewer nested functions"
            )
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise _refuse(where, text, node, "the literal")
            return self.fold(node, float, node.value)
        if isinstance(node, ast.Name):
            if node.id in self.symbols:
                return self.symbols[node.id]
            if node.id in self.constants:
                return self.constants[node.id]
            raise _refuse(where, text, node, "the unknown name" if node.id not in FUNCTIONS else "the function")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            inner = self.build(node.operand, depth + 1, calls)
            return -inner if isinstance(node.op, ast.USub) else inner
        if isinstance(node, ast.BinOp):
            return self.binary(node, depth, calls)
        if isinstance(node, ast.Call):
            return self.call(node, depth, calls)
        raise _refuse(where, text, node, _describe(node))

    def binary(self, node: ast.BinOp, depth: int, calls: int = 0):
        op = type(node.op)
        if op in _FAMILY:  # a left chain of one family, built left to right without recursing down it
            chain, family = [node], _FAMILY[op]
            while isinstance(chain[-1].left, ast.BinOp) and _FAMILY.get(type(chain[-1].left.op)) == family:
                chain.append(chain[-1].left)
            value = self.build(chain[-1].left, depth + 1, calls)
            for link in reversed(chain):
                value = self.combine(link, value, self.build(link.right, depth + 1, calls))
            return value
        if op not in _OPS:
            raise InputError(
                f"{self.where}: the operator {_OP_TEXT.get(op, '?')!r} is not allowed in an "
                f"expression (near position {node.left.end_col_offset + 1}); allowed: {_ALLOWED}"
            )
        return self.combine(node, self.build(node.left, depth + 1, calls), self.build(node.right, depth + 1, calls))

    def combine(self, node: ast.BinOp, a, b):
        op = type(node.op)
        if isinstance(a, float) and isinstance(b, float):
            return self.fold(node, _FLOAT_OPS[op], a, b)
        a, b = self.sym(a), self.sym(b)
        if op is ast.Add:
            return a + b
        if op is ast.Sub:
            return a - b
        if op is ast.Mult:
            return a * b
        if op is ast.Div:
            return a / b
        return self.sympy.Pow(a, b)

    def call(self, node: ast.Call, depth: int, calls: int = 0):
        where, text = self.where, self.text
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            raise _refuse(where, text, node.func, "the call of")
        if node.keywords:
            raise _refuse(where, text, node.keywords[0], "the keyword argument")
        name, arity = FUNCTIONS[node.func.id]
        if len(node.args) != arity or any(isinstance(a, ast.Starred) for a in node.args):
            raise InputError(
                f"{where}: {node.func.id}() takes {arity} argument(s) at position "
                f"{node.col_offset + 1}; got {len(node.args)}"
            )
        args = [self.build(a, depth + 1, calls + 1) for a in node.args]
        if all(isinstance(a, float) for a in args):
            return self.fold(node, _FLOAT_FUNCTIONS[node.func.id], *args)
        return getattr(self.sympy, name)(*(self.sym(a) for a in args))


def _describe(node: ast.AST) -> str:
    return {
        ast.Attribute: "the attribute access",
        ast.Subscript: "the subscript",
        ast.Lambda: "the lambda",
        ast.Compare: "the comparison",
        ast.BoolOp: "the boolean operator",
        ast.IfExp: "the conditional",
        ast.ListComp: "the comprehension",
        ast.GeneratorExp: "the comprehension",
        ast.SetComp: "the comprehension",
        ast.DictComp: "the comprehension",
        ast.List: "the list",
        ast.Tuple: "the tuple",
        ast.Dict: "the dict",
        ast.Set: "the set",
        ast.JoinedStr: "the string",
        ast.NamedExpr: "the assignment",
        ast.Starred: "the starred expression",
        ast.Await: "the await",
        ast.Yield: "the yield",
    }.get(type(node), f"the {type(node).__name__} expression")
