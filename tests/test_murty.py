"""Murty's k best assignments, cross-checked against brute-force enumeration and scipy."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from atnp_sumo.control import murty
from atnp_sumo.control.murty import Assignment, k_best_assignments

INF = math.inf
METHODS = ("dual", "scipy")


def brute_force(C: np.ndarray) -> list[tuple[float, frozenset]]:
    """Every maximum-cardinality assignment avoiding +inf, as (fsum cost, pairs), cheapest first."""
    n, p = C.shape
    found = []
    if n >= p:
        candidates = (tuple(zip(rows, range(p), strict=True))
                      for rows in itertools.permutations(range(n), p))
    else:
        candidates = (tuple(zip(range(n), cols, strict=True))
                      for cols in itertools.permutations(range(p), n))
    for pairs in candidates:
        values = [C[i, j] for i, j in pairs]
        if all(math.isfinite(x) for x in values):
            found.append((math.fsum(values), frozenset(pairs)))
    found.sort(key=lambda item: item[0])
    return found


def pairs_of(a: Assignment) -> frozenset:
    return frozenset(zip(a.rows.tolist(), a.cols.tolist(), strict=True))


def assert_valid(C: np.ndarray, result: list[Assignment]) -> None:
    n, p = C.shape
    size = min(n, p)
    for a in result:
        assert a.rows.shape == a.cols.shape == (size,)
        assert np.issubdtype(a.rows.dtype, np.integer) and np.issubdtype(a.cols.dtype, np.integer)
        assert len(set(a.rows.tolist())) == size and len(set(a.cols.tolist())) == size
        assert (np.diff(a.rows) > 0).all()
        assert ((a.rows >= 0) & (a.rows < n)).all() and ((a.cols >= 0) & (a.cols < p)).all()
        values = C[a.rows, a.cols]
        assert np.isfinite(values).all(), "an assignment uses a forbidden pair"
        assert a.cost == math.fsum(values.tolist())
    costs = [a.cost for a in result]
    assert costs == sorted(costs)
    assert len({pairs_of(a) for a in result}) == len(result), "an assignment is repeated"


@st.composite
def tie_matrices(draw, max_side=6):
    """Integer costs 0..3 (many ties) with some forbidden pairs, both orientations."""
    n = draw(st.integers(1, max_side))
    p = draw(st.integers(1, max_side))
    entries = st.sampled_from([0.0, 1.0, 2.0, 3.0, 0.0, 1.0, INF])
    values = draw(st.lists(entries, min_size=n * p, max_size=n * p))
    return np.array(values).reshape(n, p)


@st.composite
def float_matrices(draw, max_side=6):
    n = draw(st.integers(1, max_side))
    p = draw(st.integers(1, max_side))
    finite = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
    entries = st.one_of(finite, finite, finite, finite, finite, finite, st.just(INF))
    values = draw(st.lists(entries, min_size=n * p, max_size=n * p))
    return np.array(values).reshape(n, p)


# ----------------------------------------------------------------------------------------------
# Against brute force


def k_best_and_truth(C, k, method):
    """The k best assignments of C (checked valid) and the brute-force ranking; None, once it is
    checked that k_best_assignments says so, when C has no assignment."""
    truth = brute_force(C)
    if not truth:
        with pytest.raises(ValueError, match="infeasible"):
            k_best_assignments(C, k, method=method)
        return None
    result = k_best_assignments(C, k, method=method)
    assert_valid(C, result)
    return result, truth


@settings(max_examples=300, deadline=None)
@given(C=tie_matrices(), k=st.integers(1, 12), method=st.sampled_from(METHODS))
def test_integer_costs_match_brute_force(C, k, method):
    checked = k_best_and_truth(C, k, method)
    if checked is not None:
        result, truth = checked
        assert [a.cost for a in result] == [c for c, _ in truth[:k]]  # integer sums are exact


@settings(max_examples=150, deadline=None)
@given(C=tie_matrices(max_side=5), method=st.sampled_from(METHODS))
def test_large_k_returns_every_assignment_once(C, method):
    truth = brute_force(C)
    if not truth:
        return
    result = k_best_assignments(C, len(truth) + 3, method=method)
    assert_valid(C, result)
    assert len(result) == len(truth)
    assert {pairs_of(a) for a in result} == {pairs for _, pairs in truth}


@settings(max_examples=300, deadline=None)
@given(C=float_matrices(), k=st.integers(1, 12), method=st.sampled_from(METHODS))
def test_float_costs_match_brute_force(C, k, method):
    checked = k_best_and_truth(C, k, method)
    if checked is None:
        return
    result, truth = checked
    expected = [c for c, _ in truth[:k]]
    assert len(result) == len(expected)
    np.testing.assert_allclose([a.cost for a in result], expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("shape", [(6, 3), (3, 6), (5, 5), (4, 6)])
@pytest.mark.parametrize("method", METHODS)
def test_all_equal_costs_enumerate_every_assignment(shape, method):
    # Every assignment ties, and with n != p the assignments that differ only in which rows are
    # idle must all appear, each once (the dummy-column trap).
    C = np.full(shape, 2.0)
    n, p = shape
    count = math.perm(max(n, p), min(n, p))
    result = k_best_assignments(C, count + 10, method=method)
    assert len(result) == count
    assert_valid(C, result)
    assert all(a.cost == 2.0 * min(n, p) for a in result)


def test_best_is_scipys_optimum_and_second_is_next_best():
    C = np.array([[4.0, 1.0, 3.0], [2.0, 0.0, 5.0], [4.0, 2.0, 2.0]])  # costs 5, 6, 7, 7, 10, 11
    rows, cols = linear_sum_assignment(C)
    best, second = k_best_assignments(C, 2)
    assert best.cost == C[rows, cols].sum() == 5.0
    np.testing.assert_array_equal(best.rows, [0, 1, 2])
    np.testing.assert_array_equal(best.cols, [1, 0, 2])
    assert second.cost == 6.0  # rows 0, 1, 2 -> columns 0, 1, 2 (4 + 0 + 2), the only 6
    np.testing.assert_array_equal(second.cols, [0, 1, 2])
    assert [a.cost for a in k_best_assignments(C, 10)] == [5.0, 6.0, 7.0, 7.0, 10.0, 11.0]


def test_rectangular_orientation_follows_the_input():
    rng = np.random.default_rng(3)
    wide = rng.integers(0, 9, (3, 7)).astype(float)
    for a, b in zip(k_best_assignments(wide, 15), k_best_assignments(wide.T, 15), strict=True):
        assert a.cost == b.cost
        np.testing.assert_array_equal(a.rows, np.arange(3))  # every agent has a passenger
        assert pairs_of(a) == {(j, i) for i, j in pairs_of(b)}


def test_forbidden_pairs_are_never_used():
    C = np.array([[INF, 1.0, 2.0], [1.0, INF, 2.0], [1.0, 2.0, INF], [0.0, 0.0, 0.0]])
    result = k_best_assignments(C, 100)
    assert len(result) == len(brute_force(C))
    assert_valid(C, result)


# ----------------------------------------------------------------------------------------------
# The two methods, on bigger matrices than brute force can take


def euclidean(n, p, seed):
    rng = np.random.default_rng(seed)
    agents = rng.uniform(0.0, 40_000.0, (n, 2))
    origins = rng.uniform(0.0, 40_000.0, (p, 2))
    return np.hypot(agents[:, None, 0] - origins[None, :, 0],
                    agents[:, None, 1] - origins[None, :, 1])


@pytest.mark.parametrize("shape", [(50, 50), (60, 20), (20, 60)])
def test_dual_agrees_with_plain_murty_on_distances(shape):
    C = euclidean(*shape, seed=sum(shape))
    fast = k_best_assignments(C, 25)
    plain = k_best_assignments(C, 25, method="scipy")
    assert_valid(C, fast)
    np.testing.assert_allclose([a.cost for a in fast], [a.cost for a in plain], rtol=1e-12)


@pytest.mark.parametrize("shape", [(40, 40), (45, 15), (15, 45)])
def test_dual_agrees_with_plain_murty_on_ties_and_forbidden_pairs(shape):
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    C = rng.integers(0, 6, shape).astype(float)
    C[rng.random(shape) < 0.2] = INF
    fast = k_best_assignments(C, 40)
    plain = k_best_assignments(C, 40, method="scipy")
    assert_valid(C, fast)
    assert [a.cost for a in fast] == [a.cost for a in plain]


def test_dual_agrees_with_plain_murty_deep_into_the_ranking():
    # Brute force stops at 6 x 6; deeper rankings of somewhat larger matrices reach descendants
    # many levels down, where wrong potentials would first show.
    rng = np.random.default_rng(2024)
    compared = 0
    for trial in range(400):
        shape = tuple(int(x) for x in rng.integers(1, 13, 2))
        integer = trial % 2 == 1
        C = rng.integers(0, 10, shape).astype(float) if integer else rng.uniform(0, 3, shape)
        C[rng.random(shape) < 0.1] = INF
        try:
            plain = [a.cost for a in k_best_assignments(C, 50, method="scipy")]
        except ValueError:
            continue
        fast = [a.cost for a in k_best_assignments(C, 50)]
        if integer:
            assert fast == plain, C
        else:
            np.testing.assert_allclose(fast, plain, rtol=0, atol=1e-12, err_msg=repr(C))
        compared += 1
    assert compared > 300


def test_every_solved_node_keeps_valid_potentials(monkeypatch):
    # The dual method is correct because each solved node's potentials certify its optimum:
    # red >= 0 on allowed pairs, red == 0 on matched pairs, u <= 0, u == 0 on idle rows.
    broken = []
    checks = [0]

    def check(C, node):
        checks[0] += 1
        rows = np.flatnonzero(node.active)
        red = C[np.ix_(rows, node.free)] - node.u[rows, None] - node.v[None, node.free]
        row_at = {r: a for a, r in enumerate(rows.tolist())}
        col_at = {c: b for b, c in enumerate(node.free.tolist())}
        for r, c in node.forbidden:
            red[row_at[r], col_at[c]] = INF
        matched = red[[row_at[r] for r in node.mate[node.free].tolist()], np.arange(node.free.size)]
        idle = node.active & (node.mate_row < 0)
        if not (red.min() > -1e-9 and np.abs(matched).max() < 1e-9
                and (node.u[rows] <= 1e-9).all() and np.abs(node.u[idle]).max(initial=0) < 1e-9
                and (node.mate_row[node.mate] == np.arange(node.mate.size)).all()):
            broken.append(node)

    solve_child = murty._solve_child

    def checked_solve_child(C, CT, node, q, limit):
        child = solve_child(C, CT, node, q, limit)
        if child is not None:
            check(C, child)
        return child

    monkeypatch.setattr(murty, "_solve_child", checked_solve_child)
    rng = np.random.default_rng(8)
    for _ in range(60):
        shape = tuple(int(x) for x in rng.integers(2, 15, 2))
        C = rng.integers(0, 8, shape).astype(float)
        C[rng.random(shape) < 0.1] = INF
        try:
            k_best_assignments(C, 40)
        except ValueError:  # infeasible
            continue
    assert checks[0] > 500
    assert not broken


def test_root_fallback_without_recovered_potentials(monkeypatch):
    # If Bellman-Ford cannot certify scipy's optimum, the root comes from successive shortest
    # paths; the ranking must not change.
    C = euclidean(30, 12, seed=7)
    expected = k_best_assignments(C, 20)
    monkeypatch.setattr(murty, "_recover_potentials", lambda *args: None)
    fallback = k_best_assignments(C, 20)
    assert [a.cost for a in fallback] == pytest.approx([a.cost for a in expected], rel=1e-12)
    assert_valid(C, fallback)


def test_successive_shortest_paths_reach_scipys_optimum():
    for seed, shape in enumerate([(25, 25), (30, 10), (12, 12)]):
        C = euclidean(*shape, seed=seed)
        C[np.random.default_rng(seed).random(shape) < 0.3] = INF
        rows, cols = linear_sum_assignment(C)
        mate, u, v = murty._ssp_solve(np.ascontiguousarray(C.T))
        assert murty._total(C, mate) == pytest.approx(C[rows, cols].sum(), rel=1e-12)
        red = C - u[:, None] - v[None, :]
        assert red[np.isfinite(C)].min() > -1e-6
        assert (u <= 1e-9).all()


def test_potentials_certify_an_optimum_and_refuse_a_suboptimal_one():
    C = euclidean(40, 15, seed=5)
    CT = np.ascontiguousarray(C.T)
    tol = murty._tolerance(C)
    rows, cols = linear_sum_assignment(C)
    mate = np.empty(15, dtype=np.intp)
    mate[cols] = rows
    u, v = murty._recover_potentials(C, CT, mate, tol)
    red = C - u[:, None] - v[None, :]
    assert red.min() > -1e-6
    np.testing.assert_allclose(red[mate, np.arange(15)], 0.0, atol=1e-6)
    idle = np.setdiff1d(np.arange(40), mate)
    assert (u <= 0).all() and (u[idle] == 0).all()
    worse = mate.copy()
    worse[[0, 1]] = worse[[1, 0]]  # a feasible but (almost surely) dearer assignment
    assert murty._total(C, worse) > murty._total(C, mate)
    assert murty._recover_potentials(C, CT, worse, tol) is None  # a negative cycle never settles


def test_successive_shortest_paths_detect_infeasibility():
    C = np.array([[1.0, INF], [2.0, INF], [3.0, 4.0]])  # fine
    murty._ssp_solve(np.ascontiguousarray(C.T))
    C = np.array([[1.0, INF], [2.0, INF], [3.0, INF]])  # column 1 all forbidden
    with pytest.raises(ValueError, match="infeasible"):
        murty._ssp_solve(np.ascontiguousarray(C.T))
    C = np.array([[1.0, 2.0], [INF, INF], [INF, INF]])  # only row 0 can take anything
    with pytest.raises(ValueError, match="infeasible"):
        murty._ssp_solve(np.ascontiguousarray(C.T))


# ----------------------------------------------------------------------------------------------
# Determinism, inputs and validation


def test_same_input_gives_the_same_list():
    rng = np.random.default_rng(11)
    C = rng.integers(0, 3, (9, 7)).astype(float)  # plenty of ties
    for method in METHODS:
        first = k_best_assignments(C, 60, method=method)
        second = k_best_assignments(C.copy(), 60, method=method)
        assert [(a.cost, a.rows.tolist(), a.cols.tolist()) for a in first] == [
            (a.cost, a.rows.tolist(), a.cols.tolist()) for a in second
        ]


def test_input_is_not_modified_and_integers_are_accepted():
    C = np.array([[3, 1, 2], [1, 3, 2]], dtype=np.int64)
    before = C.copy()
    result = k_best_assignments(C, 10)
    np.testing.assert_array_equal(C, before)
    assert [a.cost for a in result] == [2.0, 3.0, 3.0, 5.0, 5.0, 6.0]  # all 6, by hand
    assert [a.cost for a in k_best_assignments([[True, False], [False, True]], 5)] == [0.0, 2.0]


@pytest.mark.parametrize("shape", [(0, 0), (0, 4), (3, 0)])
def test_empty_matrix_has_one_empty_assignment(shape):
    (only,) = k_best_assignments(np.zeros(shape), 5)
    assert only.cost == 0.0
    assert only.rows.size == only.cols.size == 0


@pytest.mark.parametrize(
    "cost, message",
    [
        (np.zeros(4), "2-D"),
        (np.zeros((2, 2, 2)), "2-D"),
        (np.array([[1.0, np.nan], [0.0, 1.0]]), "NaN"),
        (np.array([[1.0, -INF], [0.0, 1.0]]), "-inf"),
        (np.array([["a", "b"]]), "real numbers"),
        (np.array([[1 + 1j]]), "real numbers"),
        (np.array([[1e307, 1.0], [1.0, 1e307]]), "overflow"),
        (np.array([[INF, INF], [1.0, 2.0]]), "infeasible"),
        (np.array([[1.0, INF], [2.0, INF], [3.0, INF]]), "infeasible"),
        (np.array([[1.0, INF, INF], [2.0, INF, INF]]), "infeasible"),
    ],
)
@pytest.mark.parametrize("method", METHODS)
def test_bad_cost_is_rejected(cost, message, method):
    with pytest.raises(ValueError, match=message):
        k_best_assignments(cost, 3, method=method)


@pytest.mark.parametrize("k", [0, -1])
def test_k_below_one_is_rejected(k):
    with pytest.raises(ValueError, match="k must be >= 1"):
        k_best_assignments(np.eye(2), k)


@pytest.mark.parametrize("k", [1.5, "3", True, None])
def test_k_must_be_an_integer(k):
    with pytest.raises(TypeError, match="k must be an integer"):
        k_best_assignments(np.eye(2), k)


def test_numpy_integer_k_and_unknown_method():
    assert len(k_best_assignments(np.eye(3), np.int64(4))) == 4
    with pytest.raises(ValueError, match="method"):
        k_best_assignments(np.eye(2), 1, method="hungarian")
