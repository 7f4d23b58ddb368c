import base64
import math
import re

import pytest

from r900ssl.study.report import paper_numbers as pn
from r900ssl.study.report.figures import success_map, training_curves
from r900ssl.study.report.render import Figure, Report, render_markdown, write_report
from r900ssl.study.report.stats import wilson_interval
from r900ssl.study.report.tables import (
    NOT_RUN,
    Compute,
    PolicyResult,
    format_rate,
    study_tables,
    table_iv,
    table_vii,
)


def test_wilson_interval_matches_the_score_interval_formula():
    # Direct transcription: solve |p_hat - p| = z sqrt(p (1 - p) / n) for p (the score-test inversion).
    for k, n in [(0, 20), (5, 20), (16, 20), (20, 20), (3, 7)]:
        z = 1.959964
        p_hat = k / n
        a, b, c = 1 + z * z / n, -(2 * p_hat + z * z / n), p_hat * p_hat
        disc = math.sqrt(b * b - 4 * a * c)
        lo, hi = (-b - disc) / (2 * a), (-b + disc) / (2 * a)
        got = wilson_interval(k, n)
        assert got == pytest.approx((max(lo, 0), min(hi, 1)), abs=1e-7)
    assert wilson_interval(5, 20) == pytest.approx((0.1119, 0.4687), abs=1e-4)
    with pytest.raises(Exception, match="success count 21 of 20 trials"):
        wilson_interval(21, 20)


def test_paper_numbers_transcribe_the_papers_tables():
    assert pn.paper_number("IV", "pe", "moco_v3/random").text == "0.032"
    assert pn.paper_number("IV", "s_two", "mae/imagenet").value == 0.45
    assert pn.paper_number("V", "s_grasping", "resnet18").value == 0.6
    assert pn.paper_number("VII", "dp", "policy_usd").value == 36
    assert pn.paper_number("I", "pi6_4", "total_usd").text == "0.53"
    assert pn.paper_number("II", "S4", "total").value == 6663
    assert pn.paper_number("VI", "l1_avg", "pi6_4").text == "0.0546"
    assert pn.paper_number("IV", "pe", "nonexistent") is None
    # Table I's totals follow its formula: hours x ($0.06 hardware + $0.04 inference) + labour (the paper's
    # printed parts are rounded: pi5's 0.64 + 0.42 is 1.06 beside a total of 1.08).
    for row in ("pi4", "pi5", "pi6_4", "human"):
        hours = pn.paper_number("I", row, "time_h").value
        inference = 0.04 * hours if row != "human" else 0.0
        total = 0.06 * hours + inference + pn.paper_number("I", row, "labor_usd").value
        assert total == pytest.approx(pn.paper_number("I", row, "total_usd").value, abs=0.011)


def _moco_tiny(**kw):
    base = {
        "name": "moco_vit_tiny+bc_gmm",
        "policy": "bc_gmm",
        "encoder": "vit_tiny",
        "stands_for": "vit_small",
        "objective": "moco_v3",
        "pe": 0.0412,
        "success": {"s_grasping": (9, 20), "s_one": (6, 20), "s_two": (2, 20)},
        "params_m": 5.5,
        "pretrain": Compute("pretrain_moco", 0.05, "cpu", 0.0025),
        "policy_compute": Compute("policy_moco", 0.01, "cpu", 0.0005),
    }
    base.update(kw)
    return PolicyResult(**base)


def _cells(table):
    return {(label, col): cell for label, cells in table.rows for col, cell in zip(table.columns, cells)}


def test_tables_fill_measured_cells_and_say_not_run_for_the_rest():
    t = table_iv([_moco_tiny()])
    cells = _cells(t)
    assert cells[("PE ↓", "MoCo ViT-S (Random)")].measured == "0.041"
    assert cells[("PE ↓", "MoCo ViT-S (Random)")].paper == "0.032"
    assert (
        cells[("S_two ↑", "MoCo ViT-S (Random)")].measured == format_rate(2, 20) == "0.10 [0.03, 0.30] (2/20)"
    )
    assert cells[("S_two ↑", "MAE ViT-S (Random)")].measured == NOT_RUN
    assert cells[("S_two ↑", "MAE ViT-S (Random)")].paper == "0"
    assert cells[("PE ↓", "DINO ViT-S (ImageNet)")].paper == "0.253"
    assert any("vit_tiny` in place of ViT-S" in n for n in t.notes)
    assert t.measured_count() == 4

    t7 = _cells(table_vii([_moco_tiny()]))
    assert t7[("MoCo ViT-S", "Pre-training ($)")].measured == "$0.0025 (0.05 CPU-core-h)"
    assert t7[("MoCo ViT-S", "Pre-training ($)")].paper == "2250"
    assert t7[("Diffusion Policy", "PE ↓")].measured == NOT_RUN
    assert t7[("BC (end-to-end ResNet18)", "S_one ↑")].paper == "0.5"


def test_two_layer_task_results_say_which_cells_do_not_exist():
    r = _moco_tiny(task="stack_two_layer", success={"s_grasping": (9, 20), "s_two": (3, 20)})
    t = table_iv([r])
    assert _cells(t)[("S_one ↑", "MoCo ViT-S (Random)")].measured == "n/a for task"
    assert any("two-layer stacking" in n for n in t.notes)


def test_report_lists_every_promised_row_with_paper_numbers_and_no_invented_values(tmp_path):
    report = Report("R900 study: test", ["scale: test"], study_tables([_moco_tiny()], None))
    md = render_markdown(report, {})
    expected_rows = {
        "IV": ["PE ↓", "S_grasping ↑", "S_one ↑", "S_two ↑"],
        "V": ["Params (M)", "PE ↓", "S_grasping ↑", "S_one ↑", "S_two ↑"],
        "VII": ["MoCo ViT-S", "BC (end-to-end ResNet18)", "Diffusion Policy"],
    }
    for number, rows in expected_rows.items():
        section = md.split(f"### Table {number}:")[1].split("### Table")[0]
        for row in rows:
            assert f"| **{row}** (here) |" in section, (number, row)
            assert f"| {row} (paper) |" in section, (number, row)
    # A table nothing of which was measured is one line naming what fills it (no collection here).
    for number, study in (("I", "python -m r900ssl.collect"), ("II", "+study=cpu_paradigm1"), ("VI", "r900ssl.collect")):
        section = md.split(f"### Table {number}:")[1].split("###")[0].split("## ")[0]
        assert "(here)" not in section and "Not measured by this study;" in section and study in section, section
    # Every measured cell is a grey dash (not attempted), "n/a", the one result we gave, or a cost.
    here_rows = [line for line in md.splitlines() if "(here) |" in line]
    values = [v.strip() for line in here_rows for v in line.split("|")[2:-1]]
    given = {"0.041", "5.5", format_rate(9, 20), format_rate(6, 20), format_rate(2, 20),
             "$0.0025 (0.05 CPU-core-h)", "$0.0005 (0.01 CPU-core-h)", "$0 (none)", "n/a for task"}  # fmt: skip
    assert set(values) - {"–"} <= given, set(values) - {"–"} - given
    assert NOT_RUN not in md
    assert "0.032" in md.split("### Table IV:")[1].split("### Table V:")[0]  # the paper's MoCo PE beside ours


def test_html_embeds_the_figures_and_markdown_links_them(tmp_path):
    csv_path = tmp_path / "metrics.csv"
    csv_path.write_text("step,loss,lr\n0,2.0,0.1\n10,1.5,0.1\n20,nan,0.1\n30,1.0,0.1\n")
    curve = training_curves({"moco": csv_path}, tmp_path / "curves.png", "pre-training loss")
    rollouts = [
        {
            "red_start": [0.01, 0.02, 0],
            "green_start": [-0.03, 0.0, 0],
            "s_grasping": True,
            "s_one": True,
            "s_two": False,
        },
        {"red_start": [-0.05, 0.04, 0], "green_start": [0.03, -0.02, 0], "s_grasping": False},
    ]
    smap = success_map(rollouts, tmp_path / "map.png", "MoCo", ["s_grasping", "s_one", "s_two"])
    assert curve and smap
    report = Report(
        "R900 study: test",
        [],
        study_tables([], None),
        compute=[Compute("pretrain_moco", 0.5, "gpu", 1.5, 42.0)],
        figures=[Figure("Training curves", curve), Figure("Success map", smap, "start positions")],
    )
    md_path, html_path = write_report(report, tmp_path / "out")
    md, page = md_path.read_text(), html_path.read_text()
    assert "![Training curves](figures/00_curves.png)" in md
    assert (tmp_path / "out" / "figures" / "01_map.png").exists()
    blobs = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(blobs) == 2
    assert base64.b64decode(blobs[0]) == curve.read_bytes()
    assert "<td>pretrain_moco</td><td>0.5000 GPU-h</td><td>$1.50</td><td>42 s</td>" in page
    assert "Not measured by this study; python -m r900ssl.study +study=cpu_table4" in page  # no table measured


def test_training_curves_skip_missing_or_empty_logs(tmp_path):
    (tmp_path / "empty.csv").write_text("step,loss\n")
    assert (
        training_curves({"a": tmp_path / "empty.csv", "b": tmp_path / "none.csv"}, tmp_path / "x.png", "t")
        is None
    )


def test_objective_labels_are_the_papers_with_the_registry_name_as_fallback():
    from r900ssl.objectives import load_all
    from r900ssl.study.report.tables import OBJECTIVE_LABELS, objective_label

    assert set(OBJECTIVE_LABELS) <= set(load_all().names())  # every label belongs to a registered objective
    assert objective_label("moco_v3") == "MoCo" and objective_label("mae") == "MAE"
    assert objective_label("byol") == "byol"
