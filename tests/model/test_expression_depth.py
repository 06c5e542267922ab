"""Nesting is nesting, length is not (issue 19, item 7): a flat 59-term Fourier series parses; function calls
nested too deep for a second derivative are refused at once, not after minutes."""

import math
import time

import numpy as np
import pytest
import sympy

from unimarch.errors import InputError
from unimarch.model.expression import MAX_CALL_DEPTH, parse_expression
from unimarch.model.paths import path_from_spec

T = sympy.Symbol("t", real=True)


def test_a_flat_59_term_fourier_series_parses_to_the_same_function():
    terms = [(1.0 / (k + 1), k + 1) for k in range(59)]
    text = " + ".join(f"{a!r}*sin({w}*t)" for a, w in terms) + " - 0.5*t / 2 * 3"
    expr = parse_expression(text, {"t": T}, where="x")
    for t in (0.0, 0.37, 2.5):
        want = sum(a * math.sin(w * t) for a, w in terms) - 0.5 * t / 2 * 3
        assert float(expr.subs(T, t)) == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize(
    "text, value",
    [
        ("1 - 2 - 3", -4.0),
        ("8 / 2 / 2", 2.0),
        ("2 * 3 / 4 * 5", 7.5),
        ("1 - 2 + 3 - 4", -2.0),
        ("2 ** 3 ** 2", 512.0),
        ("-2 - -3 * 2", 4.0),
    ],
)
def test_flat_chains_keep_python_precedence_and_left_associativity(text, value):
    assert float(parse_expression(text, {"t": T}, where="x")) == value


def test_deep_function_nesting_is_refused_quickly():
    ok = "t"
    for _ in range(MAX_CALL_DEPTH):
        ok = f"sin({ok})"
    assert path_from_spec({"kind": "expression", "x": ok, "y": "t"}).evaluate(np.array([0.1]))[0].shape == (1, 2)
    deep = "t"
    for _ in range(58):
        deep = f"sin({deep})"
    start = time.perf_counter()
    with pytest.raises(InputError, match=rf"^path\.x nests function calls more than {MAX_CALL_DEPTH} deep"):
        path_from_spec({"kind": "expression", "x": deep, "y": "t"})
    assert time.perf_counter() - start < 5.0  # refused while parsing (was minutes of derivatives)


def test_real_nesting_is_still_bounded():
    with pytest.raises(InputError, match=r"nested more than 60 levels deep"):
        parse_expression("-" * 70 + "t", {"t": T}, where="x")
