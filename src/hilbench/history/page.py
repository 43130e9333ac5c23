"""history.html: the nights, the cases that changed or are flaky, and each case's verdict and
key metrics over time; one offline file in the report's style (inline CSS and SVG)."""

from __future__ import annotations

import os
from datetime import UTC, datetime
from html import escape
from pathlib import Path

from hilbench.campaign.summary import CRASHED, FAIL, PASS, TIMING
from hilbench.compare.metrics import DEFAULT_METRICS
from hilbench.history import DEFAULT_MAX_CASES
from hilbench.history.view import CaseHistory, HistoryView
from hilbench.reports.html import _CSS as REPORT_CSS
from hilbench.reports.svg import Series, line_chart

PAGE_FILE = "history.html"
#: Most recent entries listed in the nights table (all are in the charts).
TABLE_ENTRIES = 30
_COLOURS = {PASS: "#43a047", FAIL: "#e53935", TIMING: "#fb8c00", CRASHED: "#616161"}
_CSS = REPORT_CSS + """
.flaky{color:#8a5300;font-weight:600}.muted{color:#777}
svg.strip .cell{stroke:none}
"""


def _e(x: object) -> str:
    return escape(str(x))


def when(t: float) -> str:
    """An entry's time as UTC, to the minute."""
    return datetime.fromtimestamp(t, UTC).strftime("%Y-%m-%d %H:%M")


def _days(view: HistoryView, t: float) -> float:
    return (t - view.entries[0].time) / 86400.0


def _strip(view: HistoryView, c: CaseHistory, anchor: str, width: int = 900) -> str:
    """The case's verdict per entry as coloured cells on the time axis."""
    left, right, top, h = 60, 150, 22, 16
    pw = width - left - right
    t0, t1 = view.entries[0].time, view.entries[-1].time
    span = max(t1 - t0, 1.0)
    cell = max(1.5, pw / max(len({e.id for e, _ in c.points}), 1))
    height = top + h + 20
    parts = [f'<svg class="strip" id="{anchor}-verdicts" xmlns="http://www.w3.org/2000/svg" '
             f'width="{width}" height="{height}" viewBox="0 0 {width} {height}" role="img" '
             f'aria-label="verdicts">',
             f'<text x="{left}" y="14" class="title">Verdict per night (green pass, red fail, '
             f'orange timing degraded, grey crashed)</text>',
             f'<rect x="{left}" y="{top}" width="{pw}" height="{h}" class="plot"/>']
    for e, row in c.points:
        x = left + (e.time - t0) / span * (pw - cell)
        parts.append(f'<rect x="{x:.1f}" y="{top}" width="{cell:.1f}" height="{h}" '
                     f'fill="{_COLOURS[row.cls]}" class="cell"><title>{when(e.time)} '
                     f'{_e(row.cls)} ({_e(e.build_name)})</title></rect>')
    parts.append(f'<text x="{left}" y="{height - 2}" class="xtick" text-anchor="start">'
                 f'{when(t0)}</text><text x="{left + pw}" y="{height - 2}" class="xtick" '
                 f'text-anchor="end">{when(t1)}</text></svg>')
    return "".join(parts)


def _metric_charts(view: HistoryView, c: CaseHistory, anchor: str) -> str:
    # Short legend labels: the chart leaves ~120 px for them.
    labels = {**{m.name: m.label for m in DEFAULT_METRICS},
              "longitudinal_assist_s": "longitudinal assist", "lateral_assist_s": "lateral assist",
              "completion_s": "completion"}
    xr = (0.0, max(_days(view, view.entries[-1].time), 1.0))
    groups = (("Clearance", "distance [m]", ("min_clearance_m", "stop_clearance_m"),
               ("#1e88e5", "#43a047"), "clearance"),
              ("Assistance and completion", "time [s]",
               ("longitudinal_assist_s", "lateral_assist_s", "completion_s"),
               ("#fb8c00", "#8e24aa", "#d81b60"), "times"))
    out = []
    for title, y_label, names, colours, suffix in groups:
        series = []
        for name, colour in zip(names, colours, strict=True):
            pts = [(_days(view, e.time), row.metrics.get(name)) for e, row in c.points]
            if any(v is not None for _, v in pts):
                series.append(Series(labels[name], pts, colour))
        if series:
            out.append(line_chart(title, series, y_label=y_label, x_label="days since the "
                                  "first night shown", x_range=xr, height=190,
                                  chart_id=f"{anchor}-{suffix}"))
    return "".join(f"<div>{x}</div>" for x in out)


def _anchor(c: CaseHistory) -> str:
    return "case-" + "".join(ch if ch.isalnum() else "-" for ch in c.key.label())


def _entries(view: HistoryView) -> str:
    shown = view.entries[-TABLE_ENTRIES:][::-1]
    rows = ["<h2 id=\"nights\">Nights</h2>"]
    if len(view.entries) > len(shown):
        rows.append(f'<p class="muted">The latest {len(shown)} of {len(view.entries)} entries; '
                    f'all are in the charts.</p>')
    rows.append("<table id=\"entries\"><tr><th>time (UTC)</th><th>suite</th><th>build</th>"
                "<th>clock</th><th>runs</th><th>failed</th><th>folder</th></tr>")
    for e in shown:
        css = "fail" if e.failed else "pass"
        rows.append(f"<tr><td>{when(e.time)}</td><td>{_e(e.suite)}</td><td>{_e(e.build_name)}"
                    f"</td><td>{_e(e.clock)}</td><td class=\"num\">{e.runs}</td>"
                    f"<td class=\"num\"><span class=\"{css}\">{e.failed}</span></td>"
                    f"<td><code>{_e(e.source)}</code></td></tr>")
    rows.append("</table>")
    return "".join(rows)


def _rates(view: HistoryView) -> str:
    suites = sorted({e.suite for e in view.entries})
    palette = ("#d81b60", "#1e88e5", "#43a047", "#fb8c00", "#8e24aa", "#00897b")
    series = [Series(s, [(_days(view, e.time), 100.0 * e.failed / e.runs if e.runs else None)
                         for e in view.entries if e.suite == s], palette[i % len(palette)])
              for i, s in enumerate(suites)]
    xr = (0.0, max(_days(view, view.entries[-1].time), 1.0))
    return ("<h2 id=\"rates\">Failed runs per night</h2>" + line_chart(
        "Failed runs [% of the night's runs] per suite", series, y_label="failed [%]",
        x_label="days since the first night shown", x_range=xr, chart_id="failure-rates"))


def _changed(view: HistoryView) -> str:
    rows = [f"<h2 id=\"changed\">Cases that changed ({len(view.changed)})</h2>"]
    if not view.changed:
        rows.append("<p class=\"pass\">No case changed its verdict in the nights shown.</p>")
        return "".join(rows)
    rows.append("<table id=\"changes\"><tr><th>case</th><th>suite</th><th>night</th>"
                "<th>verdict</th><th>build before &rarr; after</th><th>failed verdicts</th>"
                "<th>reproduce</th></tr>")
    for c in view.changed:
        for ch in c.changes:
            rows.append(
                f'<tr class="{"failed" if ch.cls_after == FAIL else "passed"}"><td>'
                f'<a href="#{_anchor(c)}">{_e(c.key.label())}</a></td><td>{_e(c.suite)}</td>'
                f'<td>{when(ch.after.time)}</td><td><span class="{ch.cls_before}">'
                f'{_e(ch.cls_before)}</span> &rarr; <span class="{ch.cls_after}">'
                f'{_e(ch.cls_after)}</span></td><td>{_e(ch.build_before)} &rarr; '
                f'{_e(ch.build_after)}</td><td>{_e(", ".join(ch.failed))}</td>'
                f'<td><code>{_e(ch.reproduce or "")}</code></td></tr>')
    rows.append("</table>")
    return "".join(rows)


def _flaky(view: HistoryView) -> str:
    rows = [f"<h2 id=\"flaky\">Flaky cases ({len(view.flaky)})</h2>"]
    if not view.flaky:
        rows.append("<p>No case's real-time runs of one build disagreed.</p>")
        return "".join(rows)
    rows.append("<p>Real-time runs of one build that disagreed on the case: the bench's "
                "timing decided, not the build. Not listed as changes.</p><table id=\"flaky-"
                "table\"><tr><th>case</th><th>build</th><th>how often it failed</th></tr>")
    for c in view.flaky:
        for build, t in c.flaky.items():
            if t.flaky:
                rows.append(f'<tr><td><a href="#{_anchor(c)}">{_e(c.key.label())}</a></td>'
                            f'<td>{_e(build)}</td><td class="flaky">{_e(t.text())}</td></tr>')
    rows.append("</table>")
    return "".join(rows)


def _case_sections(view: HistoryView, max_cases: int) -> str:
    drawn = view.cases[:max_cases]
    out = [f"<h2 id=\"cases\">Cases over time ({len(drawn)} of {len(view.cases)})</h2>"]
    if len(view.cases) > len(drawn):
        left = len(view.cases) - len(drawn)
        out.append(f'<p class="muted">Changed and flaky cases first; {left} more not drawn '
                   f'(--max-cases, or --case TEXT to pick).</p>')
    for c in drawn:
        a = _anchor(c)
        tag = (' <span class="fail">changed</span>' if c.changes else "") + (
            ' <span class="flaky">flaky</span>' if c.is_flaky else "")
        out.append(f'<section><h3 id="{a}">{_e(c.key.label())} ({_e(c.suite)}){tag}</h3>'
                   f'{_strip(view, c, a)}{_metric_charts(view, c, a)}</section>')
    return "".join(out)


def render(view: HistoryView, title: str, max_cases: int = DEFAULT_MAX_CASES) -> str:
    """The whole history page."""
    if not view.entries:
        body = ("<p>The history is empty: add a night with <code>hilbench history add DIR"
                "</code>.</p>")
    else:
        first, last = view.entries[0], view.entries[-1]
        body = (f"<p>{len(view.entries)} entries (of {view.total_entries}) from "
                f"{when(first.time)} to {when(last.time)}; {len(view.cases)} cases, "
                f"<span class=\"{'fail' if view.changed else 'pass'}\">{len(view.changed)} "
                f"changed</span>, <span class=\"flaky\">{len(view.flaky)} flaky</span>.</p>"
                + _changed(view) + _flaky(view) + _rates(view) + _entries(view)
                + _case_sections(view, max_cases))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{_e(title)}</h1>{body}</body></html>\n")


def write_page(view: HistoryView, out_dir: Path, title: str,
               max_cases: int = DEFAULT_MAX_CASES) -> Path:
    """Write out_dir/history.html atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / PAGE_FILE
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(render(view, title, max_cases), encoding="utf-8")
    os.replace(tmp, path)
    return path
