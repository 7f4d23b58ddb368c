"""Eq. 1 balancing and L1_avg against direct transcriptions and brute force (paper Sec. IV-A, Tab. VI)."""

import itertools

import numpy as np
import pytest

from r900ssl.collect import balance
from r900ssl.errors import ConfigError, DataError


def _brute_force_eq1(cands, ref, k):
    """Eq. 1 as written: search every k-subset of D_{i-1} for the largest double sum."""
    best, best_val = None, -np.inf
    for subset in itertools.combinations(range(len(cands)), k):
        val = sum(np.abs(cands[i] - ref[j]).sum() for i in subset for j in range(len(ref)))
        if val > best_val + 1e-12:
            best, best_val = subset, val
    return best, best_val


def _dispersion(cands, ref, chosen):
    """The {1,2}E objective: distances to the reference plus pairwise distances within the selection."""
    to_ref = sum(np.abs(cands[i] - r).sum() for i in chosen for r in ref)
    within = sum(np.abs(cands[a] - cands[b]).sum() for a, b in itertools.combinations(chosen, 2))
    return to_ref + within


@pytest.mark.parametrize("seed", range(6))
def test_eq1_top_k_is_the_exact_argmax(seed):
    rng = np.random.default_rng(seed)
    n, m, k = 9, int(rng.integers(1, 6)), int(rng.integers(1, 6))
    cands = rng.uniform(-0.075, 0.075, (n, 2))
    ref = rng.uniform(-0.075, 0.075, (m, 2))
    chosen = balance.select_eq1(cands, ref, k)
    _, best_val = _brute_force_eq1(cands, ref, k)
    assert len(chosen) == k and len(set(chosen.tolist())) == k
    assert balance.eq1_objective(cands, ref, chosen) == pytest.approx(best_val, rel=1e-12)


def test_eq1_prefers_far_candidates_and_breaks_ties_by_order():
    ref = np.array([[0.0, 0.0]])
    cands = np.array([[0.01, 0.0], [0.0, 0.05], [0.05, 0.0], [0.02, 0.0]])
    # scores 0.01, 0.05, 0.05, 0.02: the two 0.05 ties come out in collection order.
    assert balance.select_eq1(cands, ref, 3).tolist() == [1, 2, 3]


def test_eq1_scores_match_double_loop(rng):
    cands, ref = rng.normal(size=(5, 3)), rng.normal(size=(4, 3))
    direct = [sum(abs(c[d] - r[d]) for r in ref for d in range(3)) for c in cands]
    np.testing.assert_allclose(balance.eq1_scores(cands, ref), direct)


def test_select_returns_all_when_fewer_than_k_and_first_k_for_empty_reference(rng):
    cands = rng.uniform(size=(3, 2))
    assert sorted(balance.select_eq1(cands, rng.uniform(size=(2, 2)), 50).tolist()) == [0, 1, 2]
    assert balance.select_eq1(cands, np.zeros((0, 2)), 2).tolist() == [0, 1]
    assert balance.select_first(cands, None, 2).tolist() == [0, 1]


@pytest.mark.parametrize("seed", range(5))
def test_even_greedy_takes_the_best_marginal_gain_each_step(seed):
    rng = np.random.default_rng(100 + seed)
    cands, ref = rng.uniform(-0.07, 0.07, (8, 2)), rng.uniform(-0.07, 0.07, (3, 2))
    chosen = balance.select_even(cands, ref, 4).tolist()
    for t in range(4):
        gains = {
            c: _dispersion(cands, ref, chosen[:t] + [c]) - _dispersion(cands, ref, chosen[:t])
            for c in range(8)
            if c not in chosen[:t]
        }
        assert gains[chosen[t]] == pytest.approx(max(gains.values()))
    # Greedy max-sum dispersion stays within a factor 2 of the best subset (here: usually equal).
    best = max(_dispersion(cands, ref, list(s)) for s in itertools.combinations(range(8), 4))
    assert _dispersion(cands, ref, chosen) >= 0.5 * best


def test_even_spreads_where_eq1_clusters():
    # D_i sits in the lower-left corner; D_{i-1} has a tight cluster in the upper-right corner and a
    # spread of points elsewhere. Eq. 1 takes the far cluster; the even variant mixes in spread points.
    ref = np.array([[-0.06, -0.06], [-0.055, -0.06], [-0.06, -0.05]])
    cluster = np.array([[0.06, 0.06], [0.061, 0.06], [0.06, 0.061], [0.059, 0.06]])
    spread = np.array([[0.06, -0.06], [-0.06, 0.06], [0.0, 0.05], [0.05, 0.0]])
    cands = np.concatenate([cluster, spread])
    eq1 = balance.select_eq1(cands, ref, 4)
    even = balance.select_even(cands, ref, 4)
    assert sorted(eq1.tolist()) == [0, 1, 2, 3]
    assert balance.l1_avg(cands[even]) > 5 * balance.l1_avg(cands[eq1])
    composed_even = np.concatenate([cands[even], ref])
    composed_eq1 = np.concatenate([cands[eq1], ref])
    assert balance.l1_avg(composed_even) > balance.l1_avg(composed_eq1)


def test_even_without_reference_starts_from_most_spread_point():
    cands = np.array([[0.0, 0.0], [0.001, 0.0], [0.07, 0.07], [0.0, 0.001]])
    assert balance.select_even(cands, np.zeros((0, 2)), 2).tolist() == [2, 0]


def test_l1_avg_matches_double_loop(rng):
    p = rng.uniform(-0.075, 0.075, (17, 2))
    pairs = [abs(p[i, 0] - p[j, 0]) + abs(p[i, 1] - p[j, 1]) for i in range(17) for j in range(i + 1, 17)]
    assert balance.l1_avg(p) == pytest.approx(sum(pairs) / len(pairs))
    assert balance.l1_avg(p[:1]) == 0.0


def test_l1_avg_of_uniform_workspace_is_about_ten_centimetres(rng):
    # E|U1 - U2| = L/3 per axis for U ~ Uniform(0, L): 0.05 m per axis, 0.10 m summed over x, y.
    p = rng.uniform(-0.075, 0.075, (600, 2))
    assert balance.l1_avg(p) == pytest.approx(0.10, abs=0.006)


def test_bad_inputs_name_the_problem():
    with pytest.raises(DataError, match=r"candidates must be an \(n, 2\) or \(n, 3\) array.*\(4,\)"):
        balance.select_eq1(np.zeros(4), np.zeros((1, 2)), 1)
    with pytest.raises(ConfigError, match="balance k must be a non-negative integer; found -1"):
        balance.select_eq1(np.zeros((2, 2)), np.zeros((1, 2)), -1)
    with pytest.raises(ConfigError, match="unknown balance method 'greedy'; choices: eq1, even, first"):
        balance.select("greedy", np.zeros((2, 2)), np.zeros((1, 2)), 1)
    with pytest.raises(DataError, match="non-finite"):
        balance.l1_avg([[0.0, np.nan], [0.0, 0.0]])
