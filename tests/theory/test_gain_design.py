"""Gain design: settling time/damping or poles <-> k0, k1; oracles are ODE integration and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from unimarch.errors import InputError
from unimarch.theory.gain_design import (
    block_settling_time,
    describe_block,
    design_from_poles,
    design_from_settling,
    free_response,
)


def _ode_settling(a, b, fraction=0.02):
    """2 % settling time of e'' + b e' + a e = 0, e(0) = 1, e'(0) = 0, by integrating the ODE."""
    t_end = 60.0 / (b / 2 if b * b < 4 * a else (b - math.sqrt(b * b - 4 * a)) / 2)
    t = np.linspace(0, t_end, 200001)
    sol = solve_ivp(
        lambda _t, y: [y[1], -a * y[0] - b * y[1]],
        (0, t_end),
        [1.0, 0.0],
        t_eval=t,
        rtol=1e-12,
        atol=1e-14,
        method="DOP853",
    )
    last = np.flatnonzero(np.abs(sol.y[0]) > fraction)[-1]
    return t[last]


@settings(max_examples=15, deadline=None)
@given(a=st.floats(0.2, 30.0), b=st.floats(0.2, 12.0))
def test_free_response_matches_the_ode(a, b):
    t = np.linspace(0, 5, 101)
    sol = solve_ivp(
        lambda _t, y: [y[1], -a * y[0] - b * y[1]],
        (0, 5),
        [1.0, 0.0],
        t_eval=t,
        rtol=1e-12,
        atol=1e-14,
        method="DOP853",
    )
    np.testing.assert_allclose(free_response(a, b, t), sol.y[0], atol=1e-8)


def test_free_response_is_continuous_through_the_double_root():
    t = np.linspace(0, 3, 31)
    exact = (1 + 4 * t) * np.exp(-4 * t)
    for b in (8.0, 8.0 + 1e-9, 8.0 - 1e-9):
        np.testing.assert_allclose(free_response(16.0, b, t), exact, atol=1e-8)


def test_critically_damped_paper_gains_settle_in_closed_form_time():
    x = brentq(lambda x: (1 + x) * math.exp(-x) - 0.02, 1.0, 20.0)  # (1 + w t) e^{-w t} = 0.02, w = 4
    assert block_settling_time(16.0, 8.0) == pytest.approx(x / 4.0, rel=1e-9)


@settings(max_examples=10, deadline=None)
@given(ts=st.floats(0.3, 10.0), zeta=st.floats(0.3, 2.5))
def test_design_from_settling_time_round_trip_with_ode(ts, zeta):
    d = design_from_settling(ts, zeta)
    assert d.zeta == pytest.approx(zeta, rel=1e-12)
    assert _ode_settling(d.a, d.b) == pytest.approx(ts, rel=2e-3)


@settings(max_examples=30, deadline=None)
@given(re=st.floats(-20, 5), im=st.floats(0, 10), other=st.floats(-20, 5), conj=st.booleans())
def test_design_from_poles_places_the_poles(re, im, other, conj):
    poles = [complex(re, im), complex(re, -im)] if conj else [re, other]
    d = design_from_poles(poles)
    placed = np.roots([1.0, d.b, d.a])
    for p in poles:
        assert np.min(np.abs(placed - p)) < 1e-6 * (1 + abs(p))


def test_describe_block_inverse_direction():
    d = describe_block(5.0, 5.0)  # Sec. 4.1 followers
    assert d.zeta == pytest.approx(5 / (2 * math.sqrt(5)))
    assert d.omega_n == pytest.approx(math.sqrt(5))
    assert sorted(p.real for p in d.poles) == pytest.approx(sorted(np.roots([1, 5, 5]).real))
    assert math.isinf(describe_block(-1.0, 5.0).settling_time)


@pytest.mark.parametrize(
    "call,field",
    [
        (lambda: design_from_settling(-1.0, 0.7), "settling time"),
        (lambda: design_from_settling(1.0, 0.0), "damping ratio"),
        (lambda: design_from_poles([-1 + 1j, -2]), "complex-conjugate"),
        (lambda: design_from_poles(["x", -1]), "poles"),
        (lambda: design_from_poles([-1.0]), "two"),
    ],
)
def test_bad_design_input_is_a_one_line_error(call, field):
    with pytest.raises(InputError, match=field) as info:
        call()
    assert "\n" not in str(info.value)
