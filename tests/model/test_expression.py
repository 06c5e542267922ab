"""Path expressions are data: parsed from a whitelist, never executed (scenario files are shared)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from unimarch.cli.main import main
from unimarch.errors import InputError
from unimarch.model.expression import parse_expression
from unimarch.model.paths import ExpressionPath, path_from_spec

T = sympy.Symbol("t", real=True)

# Each would run a shell command (or other code) if the text were evaluated by Python or sympify.
PAYLOADS = [
    "0.1*sin(t) + (__import__('os').system('touch {marker}') or 0)",
    "__import__('os').system('touch {marker}')",
    "open('{marker}', 'w').write('x')",
    "eval(\"open('{marker}', 'w')\")",
    "exec(\"open('{marker}', 'w')\")",
    "(lambda: open('{marker}', 'w'))()",
    "[open('{marker}', 'w') for _ in 'a']",
    "t.__class__.__mro__[1].__subclasses__()",
    "sin.__globals__['os'].system('touch {marker}')",
    "getattr(__builtins__, 'open')('{marker}', 'w')",
    "Symbol('x').__init__.__globals__",
    "Function('f')(t)",
    "S('1')",
]


@pytest.mark.parametrize("payload", PAYLOADS)
def test_payloads_are_refused_and_run_nothing(payload, tmp_path):
    marker = tmp_path / "marker"
    text = payload.format(marker=marker)
    with pytest.raises(InputError) as err:
        ExpressionPath(x=text, y="0")
    assert "\n" not in str(err.value)
    assert not marker.exists()


def _scenario_with_path(tmp_path, x: str) -> str:
    """paper-4.1 with an expression path whose x is ``x`` (a TOML basic string)."""
    from unimarch.config.presets import preset_text

    text = preset_text("paper-4.1")
    start = text.index("[path]")
    end = text.index("\n[", start) + 1
    path = f'[path]\nkind = "expression"\nx = {json.dumps(x)}\ny = "0.1*sin(0.6*t)**2"\n\n'
    file = tmp_path / "evil.toml"
    file.write_text(text[:start] + path + text[end:])
    return str(file)


@pytest.mark.parametrize("command", ["run", "analyze", "sweep"])
def test_every_entry_point_refuses_the_payload_with_exit_2(command, tmp_path, capsys):
    marker = tmp_path / "marker"
    payload = f"0.1*sin(t) + (__import__('os').system('touch {marker}') or 0)"
    file = _scenario_with_path(tmp_path, payload)
    args = {
        "run": ["run", file, "--out", str(tmp_path / "out"), "--no-plots"],
        "analyze": ["analyze", file, "--no-simulate"],
        "sweep": ["sweep", file, "--vary", "controller.k0=1:2:2", "--out", str(tmp_path / "sw")],
    }[command]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "__import__" in err and "position" in err
    assert not marker.exists()
    assert not (tmp_path / "out").exists() and not (tmp_path / "sw").exists()


def test_set_override_with_a_payload_is_refused(tmp_path, capsys):
    marker = tmp_path / "marker"
    value = f'{{kind="expression", x="__import__(\'os\').system(\'touch {marker}\')", y="0"}}'
    assert main(["run", "--set", f"path={value}", "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    assert "not allowed" in capsys.readouterr().err
    assert not marker.exists() and not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "text, token, position",
    [
        ("t.real", "t.real", 1),
        ("sin(t) + os.system", "os.system", 10),
        ("foo(t)", "foo", 1),
        ("2*t + 'a'", "'a'", 7),
        ("t if t else 1", "t if t else 1", 1),
        ("t[0]", "t[0]", 1),
    ],
)
def test_refusal_names_the_token_and_its_position(text, token, position):
    with pytest.raises(InputError, match=rf"{__import__('re').escape(repr(token))} at position {position}\b"):
        parse_expression(text, {"t": T}, where="path.x")


def test_syntax_errors_are_one_line():
    with pytest.raises(InputError) as err:
        ExpressionPath(x="sin(t", y="0")
    assert "\n" not in str(err.value) and "path.x" in str(err.value)


def test_huge_constants_fail_at_once_instead_of_hanging():
    for text in ("9**9**9**9", "10**10**10", "exp(exp(exp(1000.0)))", "1/0", "sqrt(-1)"):
        with pytest.raises(InputError, match="constant"):
            parse_expression(text, {"t": T}, where="path.x")


def test_parameter_names_must_be_plain_identifiers():
    for name in ("__import__", "t", "sin", "lambda", "a.b", "pi"):
        with pytest.raises(InputError, match="path.parameters"):
            ExpressionPath(x="t", y="0", parameters=((name, 1.0),))


def test_allowed_expressions_match_their_closed_forms():
    path = path_from_spec(
        {
            "kind": "expression",
            "x": "a*sin(w*t) + 0.5*t**2 - exp(-t)/2",
            "y": "atan2(1, 2) + sqrt(1 + t**2) - cos(pi*t)",
            "parameters": {"a": 0.3, "w": 1.7},
        }
    )
    t = np.linspace(0.0, 7.0, 11)
    m, dm, ddm = path.evaluate(t)
    a, w = 0.3, 1.7
    np.testing.assert_allclose(m[:, 0], a * np.sin(w * t) + 0.5 * t**2 - np.exp(-t) / 2, rtol=1e-13)
    np.testing.assert_allclose(dm[:, 0], a * w * np.cos(w * t) + t + np.exp(-t) / 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ddm[:, 0], -a * w**2 * np.sin(w * t) + 1 - np.exp(-t) / 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(m[:, 1], math.atan2(1, 2) + np.sqrt(1 + t**2) - np.cos(np.pi * t), rtol=1e-13)
    np.testing.assert_allclose(dm[:, 1], t / np.sqrt(1 + t**2) + np.pi * np.sin(np.pi * t), atol=1e-12)
    np.testing.assert_allclose(ddm[:, 1], (1 + t**2) ** -1.5 + np.pi**2 * np.cos(np.pi * t), atol=1e-11)


def test_non_smooth_or_undefined_paths_are_refused_before_the_run():
    for x in ("abs(t - 1)", "max(t, 1)", "sign(t)"):
        with pytest.raises(InputError, match="twice differentiable"):
            ExpressionPath(x=x, y="0")
    with pytest.raises(InputError, match="not finite at t = 0"):
        ExpressionPath(x="log(t)", y="0")


_TOKENS = st.sampled_from(
    [
        "t",
        "1",
        "2.5",
        "1e3",
        "pi",
        "e",
        "sin",
        "cos",
        "exp",
        "sqrt",
        "atan2",
        "__import__",
        "os",
        "system",
        "open",
        "eval",
        "exec",
        "lambda",
        "getattr",
        "__class__",
        "__globals__",
        "(",
        ")",
        "[",
        "]",
        "{",
        "}",
        "+",
        "-",
        "*",
        "/",
        "**",
        "%",
        "//",
        ".",
        ",",
        ":",
        "'x'",
        '"y"',
        " ",
        "if",
        "else",
        "for",
        "in",
        "=",
        "==",
        ";",
        "@",
    ]
)


@settings(max_examples=300, deadline=None)
@given(st.lists(_TOKENS, min_size=1, max_size=14))
def test_fuzzed_token_strings_parse_or_raise_input_error_only(tokens):
    text = "".join(tokens)
    try:
        expr = parse_expression(text, {"t": T}, where="path.x")
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    # whatever parses is a sympy expression in t alone built from the whitelist
    assert isinstance(expr, sympy.Basic)
    assert expr.free_symbols <= {T}
