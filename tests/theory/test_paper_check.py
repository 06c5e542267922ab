"""The printed matrices of Theorem 1's proof against the derived ones."""

from __future__ import annotations

import numpy as np
import pytest

from tests.analysis_helpers import chain, controller, tree
from unimarch.errors import InputError
from unimarch.model.laws import Gains
from unimarch.theory.error_dynamics import derive_error_dynamics, stability
from unimarch.theory.paper_check import check_gamma_ordering, check_matrices, check_velocity_claim, printed_matrices

GENERIC = {"k0": 2.0, "k1": 3.0, "c0": 5.0, "c1": 7.0}


def _dynamics(n, gains=GENERIC):
    laws = ("eta1", "eta2", "eta3")
    return {law: derive_error_dynamics(controller(law, chain(n), **gains)) for law in laws}


@pytest.mark.parametrize("n", [3, 4, 6])
def test_exactly_the_reported_misprints_differ(n):
    checks = check_matrices(_dynamics(n), Gains(**GENERIC, q0=1.0))
    assert {c.name for c in checks if not c.agrees} == {"D2", "M1", "M2", "M3"}


def test_printed_m2_is_not_hurwitz_but_the_derived_one_is():
    gains = Gains(**GENERIC, q0=1.0)
    printed = printed_matrices(4, gains)["M2"]
    assert np.max(np.linalg.eigvals(printed).real) >= -1e-12  # the zero diagonal block
    assert stability(_dynamics(4)["eta2"]).hurwitz


def test_printed_m1_gives_the_leader_the_followers_poles():
    gains = Gains(**GENERIC, q0=1.0)
    printed = printed_matrices(3, gains)["M1"]
    leader_block = printed[4:6, 4:6]
    assert np.poly(leader_block) == pytest.approx([1, GENERIC["k1"], GENERIC["k0"]])
    derived = _dynamics(3)["eta1"].M[4:6, 4:6]
    assert np.poly(derived) == pytest.approx([1, GENERIC["c1"], GENERIC["c0"]])


@pytest.mark.parametrize("formation", [chain(4), tree([0, 0, 1, 2], [4, 1, 0, 3, 2])])
def test_velocity_claim_corrected_sum_holds(formation):
    res = check_velocity_claim(formation, np.random.default_rng(0))
    assert res["corrected_max_error"] < 1e-12
    assert res["printed_max_error"] > 1e-3


def test_gamma_ordering_printed_interleaving_fails_vector_reading_holds():
    res = check_gamma_ordering(_dynamics(3)["eta3"], np.random.default_rng(1))
    assert res["vector_ordering_residual"] < 1e-12
    assert res["printed_ordering_residual"] > 1e-3


def test_printed_matrices_need_two_robots():
    with pytest.raises(InputError, match="n >= 2"):
        printed_matrices(1, Gains(**GENERIC, q0=1.0))
