"""The report's ranking: policies ordered by each success metric, adjacent rows and every row against the
random-init (frozen) encoder compared with a Fisher exact test and the Wilson intervals; markdown and html."""

import json
import math

import pytest

from r900ssl.eval.metrics import wilson_interval
from r900ssl.study.report.ranking import format_p, rank_metric, rank_results
from r900ssl.study.report.render import Report, ranking_markdown, render_html, render_markdown
from r900ssl.study.report.tables import PolicyResult, study_tables, table_iv, table_other


def _result(name, s_grasping, s_two=None, **kw):
    success = {"s_grasping": (s_grasping, 50)}
    if s_two is not None:
        success["s_two"] = (s_two, 50)
    base = {"name": name, "policy": "bc_gmm", "encoder": "vit_tiny", "stands_for": "vit_tiny",
            "objective": "moco_v3", "task": "stack_two_layer", "success": success, "input_size": 64}  # fmt: skip
    return PolicyResult(**{**base, **kw})


def _study():
    return [
        _result("untrained_vit_tiny_bc_gmm", 0, 0, objective=None, data="untrained"),
        _result("moco_vit_tiny_bc_gmm", 12, 3),
        _result("bc_end_to_end", 7, 1, objective=None, data="scratch", end_to_end=True, encoder="resnet_tiny"),
        _result("dino_vit_tiny_bc_gmm", 12, 2, objective="dino", readout="spatial_softmax"),
    ]


def test_rows_are_sorted_by_rate_ties_by_name_and_equal_rates_share_a_rank():
    ranking = rank_metric(_study(), "s_grasping")
    assert [(r.rank, r.name, r.successes, r.trials) for r in ranking.rows] == [
        (1, "dino_vit_tiny_bc_gmm", 12, 50),
        (1, "moco_vit_tiny_bc_gmm", 12, 50),
        (3, "bc_end_to_end", 7, 50),
        (4, "untrained_vit_tiny_bc_gmm", 0, 50),
    ]
    rows = {r.name: r for r in ranking.rows}
    assert rows["dino_vit_tiny_bc_gmm"].reads == "spatial_softmax, 64 px"
    assert rows["moco_vit_tiny_bc_gmm"].reads == "pooled, 64 px"
    assert rows["untrained_vit_tiny_bc_gmm"].label == "random init (frozen) ViT-tiny + bc_gmm"
    assert rows["untrained_vit_tiny_bc_gmm"].untrained and not rows["bc_end_to_end"].untrained
    assert rows["bc_end_to_end"].interval == wilson_interval(7, 50)
    assert ranking.title == "Ranking by S_grasping"


def test_adjacent_rows_and_every_row_against_random_init_are_compared_in_plain_words():
    ranking = rank_metric(_study(), "s_grasping")
    assert [c.text() for c in ranking.adjacent] == [
        "dino_vit_tiny_bc_gmm (12/50) = moco_vit_tiny_bc_gmm (12/50): not significant (Fisher p = 1.00; intervals overlap)",
        "moco_vit_tiny_bc_gmm (12/50) > bc_end_to_end (7/50): not significant (Fisher p = 0.31; intervals overlap)",
        # Fisher says significant, but 7/50's interval [0.070, 0.26] still reaches into 0/50's [0, 0.071].
        "bc_end_to_end (7/50) > untrained_vit_tiny_bc_gmm (0/50): significant (Fisher p = 0.0125; intervals overlap)",
    ]
    assert [c.text() for c in ranking.against_random] == [
        "dino_vit_tiny_bc_gmm (12/50) > untrained_vit_tiny_bc_gmm (0/50): significant (Fisher p = 0.0002; intervals disjoint)",
        "moco_vit_tiny_bc_gmm (12/50) > untrained_vit_tiny_bc_gmm (0/50): significant (Fisher p = 0.0002; intervals disjoint)",
        "bc_end_to_end (7/50) > untrained_vit_tiny_bc_gmm (0/50): significant (Fisher p = 0.0125; intervals overlap)",
    ]
    moco_vs_random = ranking.against_random[1]
    # 12/50 vs 0/50 by hand: the two tables no more probable than the observed one are x = 12 and x = 0.
    assert moco_vs_random.p == pytest.approx(2 * math.comb(50, 12) / math.comb(100, 12), rel=1e-12)
    assert moco_vs_random.significant and moco_vs_random.disjoint
    assert wilson_interval(12, 50)[0] > wilson_interval(0, 50)[1]  # disjoint = the higher interval above
    assert not ranking.adjacent[1].significant and not ranking.adjacent[1].disjoint


def test_a_random_init_row_that_wins_is_written_first_and_no_baseline_means_no_such_list():
    results = [_result("untrained_vit_tiny_bc_gmm", 9, objective=None, data="untrained"), _result("moco", 2)]
    (comparison,) = rank_metric(results, "s_grasping").against_random
    assert comparison.text() == (
        "untrained_vit_tiny_bc_gmm (9/50) > moco (2/50): not significant (Fisher p = 0.0511; intervals overlap)"
    )
    assert rank_metric([_result("a", 3), _result("b", 1)], "s_grasping").against_random == []


def test_one_ranking_per_measured_metric_in_the_tables_order():
    pooled = [r for r in _study() if r.readout == "pooled"]
    rankings = rank_results(pooled)
    assert [(r.metric, r.readout) for r in rankings] == [("s_grasping", None), ("s_two", None)]  # no S_one in two-layer
    assert [r.name for r in rankings[1].rows] == ["moco_vit_tiny_bc_gmm", "bc_end_to_end", "untrained_vit_tiny_bc_gmm"]
    assert rankings[0].title == "Ranking by S_grasping"
    # A policy that measured no rollouts of a metric is left out of that metric's ranking.
    only_one = rank_results([_result("a", 3, 1), _result("b", 2)])
    assert [r.name for r in only_one[1].rows] == ["a"] and only_one[1].adjacent == []
    assert rank_results([_result("a", 3, success={})]) == []


def test_two_readouts_are_ranked_apart_each_against_its_own_random_init_row():
    results = [
        _result("untrained_pooled", 0, objective=None, data="untrained"),
        _result("moco_pooled", 6),
        _result("untrained_spatial", 20, objective=None, data="untrained", readout="spatial_softmax"),
        _result("moco_spatial", 22, readout="spatial_softmax"),
    ]
    rankings = rank_results(results)
    assert [(r.metric, r.readout) for r in rankings] == [("s_grasping", "pooled"), ("s_grasping", "spatial_softmax")]
    pooled, spatial = rankings
    assert pooled.title == "Ranking by S_grasping, pooled readout"
    assert [r.name for r in pooled.rows] == ["moco_pooled", "untrained_pooled"]
    assert [r.name for r in spatial.rows] == ["moco_spatial", "untrained_spatial"]
    # Pre-training is judged against the random-init encoder read the same way, never across readouts.
    assert [(c.higher.name, c.lower.name) for c in pooled.against_random] == [("moco_pooled", "untrained_pooled")]
    assert [(c.higher.name, c.lower.name) for c in spatial.against_random] == [("moco_spatial", "untrained_spatial")]
    assert pooled.against_random[0].significant and not spatial.against_random[0].significant
    # The whole study, unsplit, is still one ranking when asked for.
    assert len(rank_metric(results, "s_grasping").rows) == 4


def test_p_values_are_printed_plainly():
    assert [format_p(p) for p in (1.0, 0.3079, 0.0648, 0.000231, 0.00004)] == [
        "= 1.00", "= 0.31", "= 0.0648", "= 0.0002", "< 0.0001"
    ]  # fmt: skip


def test_random_init_and_spatial_rows_go_to_other_measured_policies_not_the_papers_cells():
    results = _study()
    untrained, dino_spatial = results[0], results[3]
    assert table_iv([untrained]).measured_count() == 0
    assert table_iv([dino_spatial]).measured_count() == 0  # the paper's cells are read the paper's way: pooled
    assert table_iv([_result("dino", 12, 2, objective="dino", stands_for="vit_small")]).measured_count() == 2  # S_one: n/a for task
    other = table_other(results)
    rows = dict(other.rows)
    assert set(rows) == {"untrained_vit_tiny_bc_gmm: random init (frozen) ViT-tiny + bc_gmm",
                         "dino_vit_tiny_bc_gmm: DINO ViT-tiny + bc_gmm"}  # fmt: skip
    cells = dict(zip(other.columns, rows["untrained_vit_tiny_bc_gmm: random init (frozen) ViT-tiny + bc_gmm"], strict=True))
    assert cells["Pre-training ($)"].measured == "$0 (none)"  # nothing was pre-trained
    assert any(n.startswith("random init (frozen): the same architecture") for n in other.notes)


def test_report_prints_the_ranking_in_markdown_and_html():
    results = _study()
    report = Report("R900 study: test", [], study_tables(results), rankings=rank_results(results))
    md = render_markdown(report, {})
    section = md.split("\n## Ranking\n")[1].split("\n## Measured compute")[0]
    assert "### Ranking by S_grasping, pooled readout" in section and "### Ranking by S_two, spatial_softmax readout" in section
    assert "| 1 | dino_vit_tiny_bc_gmm: DINO ViT-tiny + bc_gmm | 12/50 | 0.24 | [0.14, 0.37] | spatial_softmax, 64 px |" in section
    assert "| 3 | untrained_vit_tiny_bc_gmm: random init (frozen) ViT-tiny + bc_gmm | 0/50 | 0.00 | [0.00, 0.07] | pooled, 64 px |" in section
    assert ("- moco_vit_tiny_bc_gmm (12/50) > untrained_vit_tiny_bc_gmm (0/50): significant "
            "(Fisher p = 0.0002; intervals disjoint)") in section  # fmt: skip
    assert "Each other row against random init (frozen):" in section
    page = render_html(report)
    assert "<h3>Ranking by S_two, pooled readout</h3>" in page
    assert ("<li>moco_vit_tiny_bc_gmm (12/50) &gt; untrained_vit_tiny_bc_gmm (0/50): significant "
            "(Fisher p = 0.0002; intervals disjoint)</li>") in page  # fmt: skip
    assert "<td>spatial_softmax, 64 px</td>" in page
    single = ranking_markdown(rank_metric([_result("a", 3)], "s_grasping"))
    assert "one policy measured this: nothing to compare" in single
    assert "\n## Ranking\n" not in render_markdown(Report("t", [], study_tables([])), {})


def test_readout_and_input_size_come_from_the_policy_run_folder(tmp_path):
    from r900ssl.study.steps import policy_readout

    keypoints, diffusion, empty = tmp_path / "kp", tmp_path / "dp", tmp_path / "none"
    for folder in (keypoints, diffusion, empty):
        folder.mkdir()
    (keypoints / "config.yaml").write_text("policy:\n  name: bc_gmm\n  readout: keypoints\nseed: 0\n")
    summary = {"encoder": {"name": "vit_small", "kwargs": {"image_size": 128}}}
    (keypoints / "train_summary.json").write_text(json.dumps(summary))
    (diffusion / "config.yaml").write_text("policy:\n  name: diffusion\n  pool: spatial_softmax\n")
    assert policy_readout(keypoints) == {"readout": "keypoints", "input_size": 128}
    assert policy_readout(diffusion) == {"readout": "pooled", "input_size": None}  # no readout key: pooled
    assert policy_readout(empty) == {"readout": "pooled", "input_size": None}


def _seeded(name, counts, **kw):
    """A row trained once per seed: ``counts`` grasps of 50 per seed, pooled in ``success``."""
    return _result(name, 0, success={"s_grasping": (sum(counts), 50 * len(counts))},
                   seed_success={"s_grasping": [(k, 50) for k in counts]}, **kw)  # fmt: skip


def test_rows_trained_with_several_seeds_are_compared_over_their_seeds():
    # cpu_table4's two spatial rows over three training seeds (docs/findings.md): the pooled
    # rollouts call the gap significant, the seeds do not.
    random_init = _seeded("untrained_spatial", [18, 16, 3], objective=None, data="untrained")
    moco = _seeded("moco_spatial", [5, 11, 0])
    ranking = rank_metric([moco, random_init], "s_grasping")
    assert [(r.name, r.successes, r.trials, r.seed_counts) for r in ranking.rows] == [
        ("untrained_spatial", 37, 150, ((18, 50), (16, 50), (3, 50))),
        ("moco_spatial", 16, 150, ((5, 50), (11, 50), (0, 50))),
    ]
    (c,) = ranking.against_random
    assert c.p < 0.05 and c.seed_p == pytest.approx(0.3) and not c.seeds_apart and not c.significant
    assert c.text() == (
        "untrained_spatial (37/150; seeds 18, 16, 3) > moco_spatial (16/150; seeds 5, 11, 0): not significant "
        "over 3 and 3 training seeds (permutation p = 0.30; seeds overlap; rollouts pooled: Fisher p = 0.0022)"
    )
    # Five seeds each, every one above: significant over seeds.
    (c,) = rank_metric([_seeded("a", [20, 18, 25, 22, 19]), _seeded("b", [3, 5, 0, 8, 2])], "s_grasping").adjacent
    assert c.seeds_apart and c.seed_p == pytest.approx(2 / 252) and c.significant
    # A row with one training is compared as before, on its rollouts.
    (c,) = rank_metric([_seeded("a", [20, 18, 25]), _result("b", 2)], "s_grasping").adjacent
    assert c.seed_p is None and c.text().startswith("a (63/150) > b (2/50): significant (Fisher p")


def test_a_seeded_report_says_what_its_tests_count_and_shows_every_seed(tmp_path):
    from r900ssl.study.report.ranking import INTRO, SEEDS_INTRO, ranking_intro

    one_run = rank_results(_study())
    seeded = rank_results([_seeded("a", [20, 18, 25]), _seeded("b", [3, 5, 0], objective=None, data="untrained")])
    assert ranking_intro(one_run) == INTRO and "one training run per row" in INTRO
    assert ranking_intro(seeded) == SEEDS_INTRO and "permutation test of the per-seed rates" in SEEDS_INTRO
    md = ranking_markdown(seeded[0])
    assert "| 63/150 (per training seed: 20, 18, 25) |" in md
    rows = dict(table_other([_seeded("b", [3, 5, 0], objective=None, data="untrained")]).rows)
    (cells,) = rows.values()
    assert any(c.measured == "0.05 [0.03, 0.10] (8/150); per training seed 3, 5, 0 of 50" for c in cells)
    report = Report("t", [], study_tables([]), rankings=seeded)
    assert SEEDS_INTRO in render_markdown(report, {}) and "per-seed rates" in render_html(report)


def test_a_pair_compared_as_neighbours_is_not_printed_again_against_random_init():
    untrained = {"objective": None, "data": "untrained"}
    two = ranking_markdown(rank_metric([_result("a", 12), _result("r", 2, **untrained)], "s_grasping"))
    assert two.count("a (12/50) > r (2/50)") == 1 and "against random init" not in two
    # a > b > r: b-r are neighbours, a-r is not, so only a-r is listed against random init
    three = ranking_markdown(rank_metric([_result("a", 12), _result("b", 6), _result("r", 2, **untrained)], "s_grasping"))
    block = three.split("Each other row against random init (frozen):")[1]
    assert "a (12/50) > r (2/50)" in block and "b (6/50) > r (2/50)" not in block
    assert three.count("b (6/50) > r (2/50)") == 1


def test_a_random_init_encoder_with_the_sincos_embedding_is_labelled_apart():
    from r900ssl.study.report.tables import result_label

    plain = _result("untrained", 0, objective=None, data="untrained")
    control = _result("untrained_sincos", 1, objective=None, data="untrained", encoder_kwargs={"pos_embed": "sincos"})
    assert result_label(plain) == "random init (frozen) ViT-tiny + bc_gmm"
    assert result_label(control) == "random init (frozen, sin-cos position embedding) ViT-tiny + bc_gmm"
    assert PolicyResult.from_dict(vars(control)).encoder_kwargs == {"pos_embed": "sincos"}  # the report's record


def test_the_headline_says_what_each_ranking_showed():
    from r900ssl.study.report.ranking import headline

    def untrained(name, k):
        return _result(name, k, objective=None, data="untrained")

    random_ahead = rank_results([untrained("rnd", 18), _result("moco", 5)])
    moco_ahead = rank_results([untrained("rnd", 2), _result("moco", 19)])
    a, b = headline(random_ahead), headline(moco_ahead)
    assert a != b
    assert a.startswith("random init (frozen)") and "no pre-trained encoder beat the random init (frozen) encoder" in a
    assert "(moco) led on S_grasping with 19/50 (0.38), ahead of the random init (frozen) encoder significantly" in b
    assert headline(rank_results([_result("a", 0), _result("b", 0)])) == (
        "No policy succeeded at S_grasping: 0 of 100 rollouts across every row.")
    assert headline([]) == "No policy was rolled out, so nothing is ranked."
