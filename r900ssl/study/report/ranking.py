"""Every evaluated policy ranked by each success metric, with which differences the trials can tell apart.

:func:`rank_results` orders the policies that measured a metric by their success rate (ties by name)
and compares each row with the next one and every row with the random-init (frozen) encoder's row, when
the study has one. A study whose heads read their encoders in more than one way (the paper's pooled
vector, a spatial softmax over the tokens) gets one ranking per readout: pre-training is judged against
the random-init encoder read the same way, so that the readout's own effect is not counted as the
encoder's. Each comparison is a two-sided Fisher exact test at :data:`ALPHA`, and whether the two 95 % Wilson
intervals are disjoint (the higher one's interval above the lower one's: the stricter criterion, the one
the project's claims use).

Rows trained once per seed (a study's ``training_seeds``) are compared over their seeds instead: an
exact permutation test of the per-seed rates (:func:`~r900ssl.eval.metrics.seed_permutation_p`), and
whether every seed of the higher row scored above every seed of the lower one. The rollouts of one
trained policy do not say how far another training of it would land, and at CPU scale that spread was
measured as large as the differences between rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from fractions import Fraction
from itertools import pairwise

from r900ssl.eval.metrics import fisher_exact_p, format_p, seed_permutation_p, wilson_interval
from r900ssl.study.report.tables import SUCCESS_ROWS, UNTRAINED_LABEL, PolicyResult, result_label

ALPHA = 0.05  # significance level of the Fisher exact test
METRIC_NAMES = {"s_grasping": "S_grasping", "s_one": "S_one", "s_two": "S_two"}  # the tables' row names


@dataclass(frozen=True)
class RankedRow:
    """One policy's count on one metric, and how its head read the encoder."""

    name: str
    label: str  # e.g. "MoCo ViT-tiny + bc_gmm"
    successes: int
    trials: int
    readout: str = "pooled"
    input_size: int | None = None  # px
    untrained: bool = False  # the random-init (frozen) encoder's row
    rank: int = 0  # 1 = best; equal rates share a rank
    seed_counts: tuple[tuple[int, int], ...] = ()  # (successes, trials) per training seed, when replicated

    @property
    def seed_rates(self) -> list[Fraction]:
        return [Fraction(k, n) for k, n in self.seed_counts]

    @property
    def rate(self) -> float:
        return self.successes / self.trials

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.trials)

    @property
    def reads(self) -> str:
        """``pooled, 64 px``: the readout and, when known, the encoder's input size."""
        return self.readout if self.input_size is None else f"{self.readout}, {self.input_size} px"


@dataclass(frozen=True)
class Comparison:
    """Two rows of one ranking: ``higher`` has the rate at least as high as ``lower``'s."""

    higher: RankedRow
    lower: RankedRow
    p: float  # two-sided Fisher exact test of the (pooled) rollout counts
    disjoint: bool  # the higher row's Wilson interval lies above the lower row's
    seed_p: float | None = None  # exact permutation test over training seeds, when both rows have several
    seeds_apart: bool | None = None  # every seed of the higher row above every seed of the lower row

    @property
    def significant(self) -> bool:
        return (self.p if self.seed_p is None else self.seed_p) < ALPHA

    def text(self) -> str:
        """``a (12/50) > b (0/50): significant (Fisher p = 0.0002; intervals disjoint)``; over seeds
        ``a (37/150; seeds 18, 16, 3) > b (16/150; seeds 5, 11, 0): not significant over 3 and 3
        training seeds (permutation p = 0.30; seeds overlap; rollouts pooled: Fisher p = 0.0009)``."""
        h, lo = self.higher, self.lower
        relation = "=" if _rate(h) == _rate(lo) else ">"
        verdict = "significant" if self.significant else "not significant"
        if self.seed_p is None:
            intervals = "intervals disjoint" if self.disjoint else "intervals overlap"
            return (
                f"{h.name} ({h.successes}/{h.trials}) {relation} {lo.name} ({lo.successes}/{lo.trials}): "
                f"{verdict} (Fisher p {format_p(self.p)}; {intervals})"
            )
        apart = "every seed above" if self.seeds_apart else "seeds overlap"
        return (
            f"{h.name} ({_seed_text(h)}) {relation} {lo.name} ({_seed_text(lo)}): {verdict} over "
            f"{len(h.seed_counts)} and {len(lo.seed_counts)} training seeds (permutation p {format_p(self.seed_p)}; "
            f"{apart}; rollouts pooled: Fisher p {format_p(self.p)})"
        )


def _seed_text(row: RankedRow) -> str:
    return f"{row.successes}/{row.trials}; seeds {', '.join(str(k) for k, _ in row.seed_counts)}"


@dataclass
class Ranking:
    metric: str  # s_grasping | s_one | s_two
    rows: list[RankedRow]
    adjacent: list[Comparison] = field(default_factory=list)  # row i against row i + 1
    against_random: list[Comparison] = field(default_factory=list)  # every row against a random-init row
    readout: str | None = None  # the one readout of these rows, when the study ranks per readout

    @property
    def title(self) -> str:
        title = f"Ranking by {METRIC_NAMES.get(self.metric, self.metric)}"
        return title if self.readout is None else f"{title}, {self.readout} readout"


def _rate(row: RankedRow) -> Fraction:
    return Fraction(row.successes, row.trials)  # exact: 1/3 and 2/6 tie


def compare(a: RankedRow, b: RankedRow) -> Comparison:
    """Fisher exact test and Wilson-interval overlap of two rows, the higher rate first (``a`` on a tie)."""
    higher, lower = (a, b) if _rate(a) >= _rate(b) else (b, a)
    p = fisher_exact_p(higher.successes, higher.trials, lower.successes, lower.trials)
    disjoint = higher.interval[0] > lower.interval[1]
    if len(higher.seed_counts) < 2 or len(lower.seed_counts) < 2:
        return Comparison(higher, lower, p, disjoint)
    seed_p = seed_permutation_p(higher.seed_rates, lower.seed_rates)
    apart = min(higher.seed_rates) > max(lower.seed_rates)
    return Comparison(higher, lower, p, disjoint, seed_p, apart)


def rank_metric(results: list[PolicyResult], metric: str, readout: str | None = None) -> Ranking | None:
    """The policies that measured ``metric`` (those whose head reads ``readout``, when given), best first,
    with the comparisons; None when none did."""
    rows = [
        RankedRow(r.name, result_label(r), *r.success[metric], readout=r.readout, input_size=r.input_size,
                  untrained=r.untrained, seed_counts=tuple(r.seed_success.get(metric, ())))
        for r in results
        if metric in r.success and r.success[metric][1] > 0 and readout in (None, r.readout)
    ]
    if not rows:
        return None
    rows.sort(key=lambda row: (-_rate(row), row.name))
    ranked = []
    for i, row in enumerate(rows):  # competition ranking: 1, 2, 2, 4
        rank = ranked[-1].rank if i and _rate(row) == _rate(ranked[-1]) else i + 1
        ranked.append(replace(row, rank=rank))
    adjacent = [compare(a, b) for a, b in pairwise(ranked)]
    against, seen = [], set()
    for baseline in (row for row in ranked if row.untrained):
        for row in ranked:
            pair = frozenset((row.name, baseline.name))
            if row.name != baseline.name and pair not in seen:
                seen.add(pair)
                against.append(compare(row, baseline))
    return Ranking(metric, ranked, adjacent, against, readout)


def rank_results(results: list[PolicyResult]) -> list[Ranking]:
    """One :class:`Ranking` per success metric any result measured, in the tables' order; per readout
    (``pooled`` first) when the results use more than one."""
    readouts = sorted({r.readout for r in results}, key=lambda name: (name != "pooled", name))
    groups = [None] if len(readouts) < 2 else readouts
    rankings = (rank_metric(results, metric, readout) for metric in SUCCESS_ROWS for readout in groups)
    return [r for r in rankings if r is not None]


INTRO = (
    "Every evaluated policy by its success rate on each metric (ties by name; equal rates share a rank), "
    f"then each row against the next and every row against the {UNTRAINED_LABEL} encoder's row when the "
    f"study has one. Significant: two-sided Fisher exact test, p < {ALPHA}. Intervals disjoint: the higher "
    "row's 95 % Wilson interval lies above the lower row's, the stricter criterion. Both count the rollouts "
    "of one training run per row: they do not include the spread between training seeds, which at CPU scale "
    "was measured as large as the differences between rows (docs/findings.md). A study run with "
    "`training_seeds=[0,1,2,3,4]` trains every row once per seed and tests the rows over their seeds."
)
SEEDS_INTRO = (
    "Every evaluated policy by its success rate on each metric, the rollouts of all its training seeds "
    "together (ties by name; equal rates share a rank), then each row against the next and every row "
    f"against the {UNTRAINED_LABEL} encoder's row when the study has one. Rows trained with several seeds "
    "are compared over their seeds: significant means that an exact permutation test of the per-seed rates "
    f"gives p < {ALPHA}, and 'every seed above' is the stricter criterion. The Fisher p beside it counts "
    "the pooled rollouts as if they were independent, which leaves out the spread between trainings. "
    "Three seeds against three cannot reach p < 0.1; five against five can reach 0.008."
)


def ranking_intro(rankings: list[Ranking]) -> str:
    """The ranking section's first paragraph: what its tests count."""
    seeded = any(len(row.seed_counts) > 1 for r in rankings for row in r.rows)
    return SEEDS_INTRO if seeded else INTRO


def headline(rankings: list[Ranking]) -> str:
    """One sentence of what the run showed, from the first metric's rankings: which row led, and whether
    its lead is established (over the random-init encoder when the study has one, else over the next
    row); every row at zero says so instead."""
    if not rankings:
        return "No policy was rolled out, so nothing is ranked."
    metric = rankings[0].metric
    name = METRIC_NAMES.get(metric, metric)
    candidates = [r for r in rankings if r.metric == metric]
    best = max(candidates, key=lambda r: (_rate(r.rows[0]), -candidates.index(r)))
    top = best.rows[0]
    if top.successes == 0:
        trials = sum(row.trials for r in candidates for row in r.rows)
        return f"No policy succeeded at {name}: 0 of {trials} rollouts across every row."
    where = f" under the {best.readout} readout" if best.readout else ""
    lead = f"{top.label} ({top.name}) led on {name}{where} with {top.successes}/{top.trials} ({top.rate:.2f})"
    if top.untrained:
        return f"{lead}: no pre-trained encoder beat the {UNTRAINED_LABEL} encoder here."
    versus = next((c for c in best.against_random if top.name in (c.higher.name, c.lower.name)), None)
    if versus is not None:
        test = f"permutation p {format_p(versus.seed_p)}" if versus.seed_p is not None else f"Fisher p {format_p(versus.p)}"
        verdict = "significantly" if versus.significant else "but not significantly"
        return f"{lead}, ahead of the {UNTRAINED_LABEL} encoder {verdict} ({test})."
    if len(best.rows) == 1:
        return f"{lead}; it is the only row, so nothing is compared."
    nxt = best.adjacent[0]
    verdict = "a significant lead" if nxt.significant else "a lead that is not significant"
    return f"{lead}, {verdict} over {nxt.lower.name} ({nxt.lower.successes}/{nxt.lower.trials})."
