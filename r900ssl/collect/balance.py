"""Data-distribution balancing for staged bootstrapping (paper Sec. IV-A, Eq. 1, Tab. VI).

Eq. 1 chooses, from the successful episodes of the previous stage ``D_{i-1}``, the ``k = 50`` whose
green-cube start positions ``p`` are farthest, in summed L1 distance, from those of the new stage
``D_i``::

    D'_{i-1} = argmax_{S subset D_{i-1}, |S| = k}  sum_{p_i in S} sum_{p_j in D_i} ||p_i - p_j||_1

The objective is *separable*: it is a sum over the chosen candidates of a per-candidate score
``s(p_i) = sum_{p_j in D_i} ||p_i - p_j||_1`` that does not depend on which other candidates are
chosen. The exact argmax is therefore the ``k`` candidates with the largest scores
(:func:`select_eq1`); ``tests/collect/test_balance.py`` checks this against a brute-force search over
all subsets.

Because a top-``k`` by distance to ``D_i`` may pick a tight cluster in the one corner ``D_i`` does not
cover, the paper's "enforced even distribution" variant (``S_3^{1,2}E``, ``S_6^{4,5}E``) is read here as
a max-dispersion selection (:func:`select_even`): candidates are added greedily, each maximising its
summed L1 distance to ``D_i`` *and to the candidates already chosen*, so the chosen set also spreads
out within itself. See docs/collect.md for this interpretation.

:func:`l1_avg` is the ``L_1^avg`` metric of Tab. VI and Fig. 5: the mean L1 distance over all
unordered pairs of start positions in a set.

>>> import numpy as np
>>> cands = np.array([[0.0, 0.0], [0.05, 0.05], [-0.05, 0.05]])
>>> ref = np.array([[0.0, 0.01]])
>>> select_eq1(cands, ref, 2).tolist()
[1, 2]
>>> round(l1_avg(np.array([[0.0, 0.0], [0.01, 0.02]])), 6)
0.03
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from r900ssl.errors import ConfigError, DataError, unknown_choice


def _positions(p, name: str) -> np.ndarray:
    arr = np.asarray(p, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise DataError(
            f"{name} must be an (n, 2) or (n, 3) array of start positions; found shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name} contains non-finite start positions")
    return arr


def l1_distances(a, b) -> np.ndarray:
    """``(n, m)`` matrix of L1 distances ``||a_i - b_j||_1``."""
    a, b = _positions(a, "a"), _positions(b, "b")
    if a.shape[1] != b.shape[1]:
        raise DataError(f"position sets differ in dimension: {a.shape[1]} vs {b.shape[1]}")
    return np.abs(a[:, None, :] - b[None, :, :]).sum(axis=-1)


def eq1_scores(candidates, reference) -> np.ndarray:
    """Per-candidate Eq. 1 score: ``s_i = sum_j ||c_i - r_j||_1`` over the reference set ``D_i``."""
    return l1_distances(candidates, reference).sum(axis=1)


def eq1_objective(candidates, reference, chosen) -> float:
    """Eq. 1's objective for the chosen candidate indices (the double sum, written out)."""
    cands, ref = _positions(candidates, "candidates"), _positions(reference, "reference")
    return float(sum(np.abs(cands[i] - ref[j]).sum() for i in chosen for j in range(len(ref))))


def _check_k(n: int, k: int) -> int:
    if not isinstance(k, (int, np.integer)) or k < 0:
        raise ConfigError(f"balance k must be a non-negative integer; found {k!r}")
    return min(int(k), n)


def select_eq1(candidates, reference, k: int) -> np.ndarray:
    """Exact argmax of Eq. 1: indices of the ``k`` candidates with the largest summed L1 distance to
    ``reference``, in decreasing score; ties go to the earlier candidate (collection order).

    If there are ``<= k`` candidates all are returned. An empty reference makes every score 0, so the
    first ``k`` candidates (collection order) are returned.
    """
    cands = _positions(candidates, "candidates")
    k = _check_k(len(cands), k)
    ref = _positions(reference, "reference") if len(np.asarray(reference)) else np.zeros((0, cands.shape[1]))
    scores = eq1_scores(cands, ref) if len(ref) else np.zeros(len(cands))
    # lexsort: last key is primary -> sort by -score, then by index (stable tie-break).
    order = np.lexsort((np.arange(len(cands)), -scores))
    return order[:k].astype(np.int64)


def select_even(candidates, reference, k: int) -> np.ndarray:
    """The "enforced even distribution" selection ({1,2}E): greedy max-sum dispersion.

    Step t adds the candidate maximising ``sum_{r in reference} ||c - r||_1 + sum_{s in chosen} ||c - s||_1``,
    i.e. Eq. 1's score plus the distances to the candidates picked so far, so the selection spreads
    over the workspace instead of collecting in one far corner. Ties go to the earlier candidate.
    With an empty reference the first pick is the candidate farthest from all others.
    """
    cands = _positions(candidates, "candidates")
    k = _check_k(len(cands), k)
    if k == 0:
        return np.zeros(0, dtype=np.int64)
    ref = _positions(reference, "reference") if len(np.asarray(reference)) else np.zeros((0, cands.shape[1]))
    within = l1_distances(cands, cands)
    # running[c] = the objective gained by adding c: distances to the reference and to the chosen set.
    running = eq1_scores(cands, ref) if len(ref) else np.zeros(len(cands))
    available = np.ones(len(cands), dtype=bool)
    chosen: list[int] = []
    for t in range(k):
        # Without a reference the first pick has no distances yet: seed with the most spread-out point.
        values = within.sum(axis=1) if (t == 0 and not len(ref)) else running
        best = int(np.argmax(np.where(available, values, -np.inf)))  # first maximum: earlier wins ties
        chosen.append(best)
        available[best] = False
        running = running + within[best]
    return np.asarray(chosen, dtype=np.int64)


def select_first(candidates, reference, k: int) -> np.ndarray:
    """No balancing: the first ``k`` candidates in collection order."""
    n = len(_positions(candidates, "candidates"))
    return np.arange(_check_k(n, k), dtype=np.int64)


SELECTORS: dict[str, Callable[..., np.ndarray]] = {
    "eq1": select_eq1,
    "even": select_even,
    "first": select_first,
}


def select(method: str, candidates, reference, k: int) -> np.ndarray:
    """Dispatch on a config name: ``eq1`` (Eq. 1), ``even`` ({1,2}E), ``first`` (no balancing)."""
    if method not in SELECTORS:
        raise unknown_choice("balance method", method, SELECTORS)
    return SELECTORS[method](candidates, reference, k)


def l1_avg(positions) -> float:
    """``L_1^avg``: mean L1 distance over all unordered pairs ``i < j`` (Tab. VI). 0 for < 2 points."""
    p = _positions(positions, "positions")
    n = len(p)
    if n < 2:
        return 0.0
    d = l1_distances(p, p)
    return float(d[np.triu_indices(n, k=1)].mean())
