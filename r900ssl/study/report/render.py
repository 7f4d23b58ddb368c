"""Write a study's ``report.md`` and a self-contained ``report.html`` (figures embedded as base64 PNG).

Each table prints, for every row, the value measured here and, on the line below, the paper's value,
so the two can be read side by side. A value the study did not attempt is a grey "–"; a table it measured
nothing of is one line that names the studies that fill it.
"""

from __future__ import annotations

import base64
import html
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from r900ssl.io import atomic_write_text
from r900ssl.study.report.ranking import Ranking, ranking_intro
from r900ssl.study.report.tables import FILLED_BY, NOT_RUN, Compute, Table, usd

NOT_ATTEMPTED = "–"  # how a cell the study did not attempt is drawn


@dataclass
class Figure:
    title: str
    path: Path  # a PNG file
    caption: str = ""


@dataclass
class Report:
    title: str
    summary: list[str]  # one line each: what ran, at which scale, on which machine
    tables: list[Table]
    compute: list[Compute] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    sections: list[tuple[str, str]] = field(default_factory=list)  # (heading, markdown body)
    rankings: list[Ranking] = field(default_factory=list)  # one per success metric measured
    headline: str = ""  # one sentence: what the run showed (ranking.headline)


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def _shown(text: str) -> str:
    return NOT_ATTEMPTED if text == NOT_RUN else text


def empty_table_line(table: Table) -> str:
    """The one line of a table the study measured nothing of."""
    where = FILLED_BY.get(table.number)
    return f"Not measured by this study{'; ' + where + ' fills it' if where else ''}."


def table_markdown(table: Table) -> str:
    lines = [f"### Table {table.number}: {table.title}", ""]
    if not table.measured_count():
        return "\n".join([*lines, empty_table_line(table)]) + "\n"
    lines.append("| | " + " | ".join(_md_escape(c) for c in table.columns) + " |")
    lines.append("|---|" + "---|" * len(table.columns))
    for label, cells in table.rows:
        lines.append(
            f"| **{_md_escape(label)}** (here) | " + " | ".join(_md_escape(_shown(c.measured)) for c in cells) + " |"
        )
        lines.append(
            f"| {_md_escape(label)} (paper) | " + " | ".join(_md_escape(c.paper or "-") for c in cells) + " |"
        )
    if table.notes:
        lines.append("")
        lines.extend(f"- {n}" for n in table.notes)
    return "\n".join(lines) + "\n"


RANKING_COLUMNS = ("Rank", "Policy", "Successes / trials", "Rate", "95 % Wilson interval", "Readout, encoder input")


def _ranking_cells(ranking: Ranking) -> list[list[str]]:
    cells = []
    for row in ranking.rows:
        lo, hi = row.interval
        counts = f"{row.successes}/{row.trials}"
        if len(row.seed_counts) > 1:
            counts += f" (per training seed: {', '.join(str(k) for k, _ in row.seed_counts)})"
        cells.append([str(row.rank), f"{row.name}: {row.label}", counts,
                      f"{row.rate:.2f}", f"[{lo:.2f}, {hi:.2f}]", row.reads])  # fmt: skip
    return cells


def _comparison_lists(ranking: Ranking) -> list[tuple[str, list[str]]]:
    """(heading, lines) of the comparisons; a single row gets one line saying there is nothing to compare."""
    if len(ranking.rows) < 2:
        return [("Comparisons", ["one policy measured this: nothing to compare"])]
    lists = [("Each row against the next", [c.text() for c in ranking.adjacent])]
    # A pair already compared as neighbours is not printed twice (two rows: the only pair is both).
    shown = {frozenset((c.higher.name, c.lower.name)) for c in ranking.adjacent}
    others = [c.text() for c in ranking.against_random if frozenset((c.higher.name, c.lower.name)) not in shown]
    if others:
        lists.append(("Each other row against random init (frozen)", others))
    return lists


def ranking_markdown(ranking: Ranking) -> str:
    lines = [f"### {ranking.title}", "", "| " + " | ".join(RANKING_COLUMNS) + " |",
             "|" + "---|" * len(RANKING_COLUMNS)]  # fmt: skip
    lines += ["| " + " | ".join(_md_escape(c) for c in row) + " |" for row in _ranking_cells(ranking)]
    for heading, items in _comparison_lists(ranking):
        lines += ["", f"{heading}:", ""] + [f"- {_md_escape(item)}" for item in items]
    return "\n".join(lines) + "\n"


def ranking_html(ranking: Ranking) -> str:
    h = [f"<h3>{html.escape(ranking.title)}</h3>", "<table>"]
    h.append("<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in RANKING_COLUMNS) + "</tr>")
    for row in _ranking_cells(ranking):
        h.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
    h.append("</table>")
    for heading, items in _comparison_lists(ranking):
        h.append(f"<p>{html.escape(heading)}:</p><ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>")
    return "\n".join(h)


def compute_markdown(compute: list[Compute]) -> str:
    if not compute:
        return "No step has run yet.\n"
    lines = ["| Step | Wall-clock x devices | Cost | CPU time |", "|---|---|---|---|"]
    for c in compute:
        unit = "GPU-h" if c.device_kind == "gpu" else "CPU-core-h"
        cpu = "" if c.cpu_s is None else f"{c.cpu_s:.0f} s"
        lines.append(f"| {c.step} | {c.hours:.4f} {unit} | {c.text().split(' (')[0]} | {cpu} |")
    total = sum(c.usd for c in compute)
    hours = sum(c.hours for c in compute)
    cpu_total = sum(c.cpu_s or 0.0 for c in compute)
    lines.append(f"| **total** | {hours:.4f} device-h | **{usd(total)}** | {cpu_total:.0f} s |")
    return "\n".join(lines) + "\n"


def render_markdown(report: Report, figure_links: dict[str, str]) -> str:
    """``figure_links`` maps each figure's title to the relative path the Markdown links to."""
    out = [f"# {report.title}", ""]
    if report.headline:
        out += [f"**{report.headline}**", ""]
    out.extend(f"- {line}" for line in report.summary)
    out.append("")
    out.append(
        "Success rates: measured rate, 95 % Wilson interval, (successes/trials). Each row shows the value "
        f"measured here and, below it, the paper's value. {NOT_ATTEMPTED} = this study did not attempt it."
    )
    out.append("")
    for table in report.tables:
        out.append(table_markdown(table))
    if report.rankings:
        out.append(f"## Ranking\n\n{ranking_intro(report.rankings)}\n")
        out.extend(ranking_markdown(r) for r in report.rankings)
    out.append("## Measured compute\n")
    out.append(
        "Cost = each step's wall-clock x devices at the study's $/device-hour (as the paper prices A100-hours). "
        "On a shared machine wall-clock overstates a step's cost; CPU time is what it used.\n"
    )
    out.append(compute_markdown(report.compute))
    for heading, body in report.sections:
        out.append(f"## {heading}\n\n{body}\n")
    if report.figures:
        out.append("## Figures\n")
        for fig in report.figures:
            out.append(f"### {fig.title}\n\n![{fig.title}]({figure_links[fig.title]})\n")
            if fig.caption:
                out.append(f"{fig.caption}\n")
    return "\n".join(out)


_CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:3px 8px;font-size:13px}
tr.paper td{color:#777;background:#fafafa}th{background:#f0f0f0}img{max-width:100%;border:1px solid #ddd}
.none{color:#aaa;text-align:center}.headline{font-size:15px}"""


def _cell_html(text: str) -> str:
    return f'<td class="none">{NOT_ATTEMPTED}</td>' if text == NOT_RUN else f"<td>{html.escape(text)}</td>"


def table_html(table: Table) -> str:
    h = [f"<h3>Table {table.number}: {html.escape(table.title)}</h3>"]
    if not table.measured_count():
        return h[0] + f"<p>{html.escape(empty_table_line(table)).replace('`', '')}</p>"
    h.append("<table>")
    h.append("<tr><th></th>" + "".join(f"<th>{html.escape(c)}</th>" for c in table.columns) + "</tr>")
    for label, cells in table.rows:
        h.append(
            f"<tr><td><b>{html.escape(label)}</b> (here)</td>"
            + "".join(_cell_html(c.measured) for c in cells)
            + "</tr>"
        )
        h.append(
            f'<tr class="paper"><td>{html.escape(label)} (paper)</td>'
            + "".join(f"<td>{html.escape(c.paper or '-')}</td>" for c in cells)
            + "</tr>"
        )
    h.append("</table>")
    if table.notes:
        h.append("<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in table.notes) + "</ul>")
    return "\n".join(h)


def render_html(report: Report) -> str:
    """One self-contained page: every figure is inlined as a base64 PNG."""
    h = ["<!doctype html><html><head><meta charset='utf-8'>", f"<title>{html.escape(report.title)}</title>"]
    h.append(f"<style>{_CSS}</style></head><body><h1>{html.escape(report.title)}</h1>")
    if report.headline:
        h.append(f"<p class='headline'><b>{html.escape(report.headline)}</b></p>")
    h.append("<ul>")
    h.extend(f"<li>{html.escape(line)}</li>" for line in report.summary)
    h.append(
        "</ul><p>Success rates: measured rate, 95 % Wilson interval, (successes/trials). Grey rows: the paper.</p>"
    )
    h.extend(table_html(t) for t in report.tables)
    if report.rankings:
        h.append(f"<h2>Ranking</h2><p>{html.escape(ranking_intro(report.rankings))}</p>")
        h.extend(ranking_html(r) for r in report.rankings)
    h.append(
        "<h2>Measured compute</h2><table><tr><th>Step</th><th>Wall-clock x devices</th><th>Cost</th>"
        "<th>CPU time</th></tr>"
    )
    for c in report.compute:
        unit = "GPU-h" if c.device_kind == "gpu" else "CPU-core-h"
        cpu = "" if c.cpu_s is None else f"{c.cpu_s:.0f} s"
        h.append(
            f"<tr><td>{html.escape(c.step)}</td><td>{c.hours:.4f} {unit}</td>"
            f"<td>{html.escape(c.text().split(' (')[0])}</td><td>{cpu}</td></tr>"
        )
    h.append("</table>")
    for heading, body in report.sections:
        h.append(f"<h2>{html.escape(heading)}</h2><pre style='white-space: pre-wrap'>{html.escape(body)}</pre>")
    if report.figures:
        h.append("<h2>Figures</h2>")
    for fig in report.figures:
        data = base64.b64encode(Path(fig.path).read_bytes()).decode()
        h.append(
            f"<h3>{html.escape(fig.title)}</h3><img alt='{html.escape(fig.title)}' src='data:image/png;base64,{data}'>"
        )
        if fig.caption:
            h.append(f"<p>{html.escape(fig.caption)}</p>")
    h.append("</body></html>")
    return "\n".join(h)


def write_report(report: Report, out_dir: str | Path) -> tuple[Path, Path]:
    """Copy the figures to ``out_dir/figures/`` and write ``report.md`` and ``report.html`` atomically."""
    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    links = {}
    for i, fig in enumerate(report.figures):
        name = f"{i:02d}_{Path(fig.path).name}"
        if Path(fig.path).resolve() != (fig_dir / name).resolve():
            shutil.copyfile(fig.path, fig_dir / name)
        links[fig.title] = f"figures/{name}"
    md, page = out_dir / "report.md", out_dir / "report.html"
    for path, text in ((md, render_markdown(report, links)), (page, render_html(report))):
        atomic_write_text(path, text)
    return md, page
