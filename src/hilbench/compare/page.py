"""compare.html: one self-contained page in the report's style (inline CSS and SVG, no
script, nothing fetched), regressions first with the commands that reproduce them."""

from __future__ import annotations

import os
from html import escape
from pathlib import Path

from hilbench.compare.engine import (
    FIXED,
    FLAKY,
    INCONCLUSIVE,
    ONLY_BASE,
    ONLY_CAND,
    REGRESSED,
    STILL_FAILING,
    CaseResult,
    Comparison,
    FactorRow,
)
from hilbench.compare.metrics import Metric, MetricChange
from hilbench.compare.sides import Side

# The report's own style sheet, so the two pages look alike; a few rules of our own.
from hilbench.reports.html import _CSS as REPORT_CSS
from hilbench.reports.svg import fmt, nice_ticks

PAGE_FILE = "compare.html"
#: Cases a metric's dumbbell chart shows at most (the largest changes).
MAX_CHART_CASES = 40
_CSS = REPORT_CSS + """
.worse{color:#b3261e;font-weight:600}.better{color:#137333}.changed{color:#8a5300}
.flaky{color:#8a5300;font-weight:600}.muted{color:#777}
tr.regressed td{background:#fdecea}tr.flaky td{background:#fff4e0}tr.fixed td{background:#e9f5ec}
svg .base{stroke:#757575}svg .cand{stroke:#d81b60}
"""
_STATUS_CSS = {REGRESSED: "fail", FIXED: "pass", FLAKY: "flaky", INCONCLUSIVE: "note",
               STILL_FAILING: "fail"}


def _e(x: object) -> str:
    return escape(str(x))


def _anchor(r: CaseResult) -> str:
    return "case-" + "".join(c if c.isalnum() else "-" for c in r.key.label())


def _num(v: float | None, metric: Metric | None = None) -> str:
    if v is None:
        return "&ndash;"
    digits = metric.digits if metric else 3
    return f"{v:.{digits}f}"


def _change(m: MetricChange, metric: Metric) -> str:
    if m.base is None and m.cand is None:
        return '<span class="muted">&ndash;</span>'
    delta = "" if m.delta is None else f" ({m.delta:+.{metric.digits}f})"
    css = f' class="{m.flag}"' if m.flag else ""
    gate = " gated" if m.gated else ""
    return (f"<span{css}>{_num(m.base, metric)} &rarr; {_num(m.cand, metric)}{delta}"
            f"{' ' + m.flag + gate if m.flag else ''}</span>")


def _sides(c: Comparison) -> str:
    rows = ["<h2>Builds</h2><table id=\"builds\"><tr><th>side</th><th>folder</th><th>kind</th>"
            "<th>build</th><th>binary SHA-256</th><th>options</th><th>clock</th><th>runs</th>"
            "</tr>"]
    for label, s in (("BASE", c.base), ("CAND", c.cand)):
        builds = list(s.builds.values()) or [None]
        for b in builds:
            note = " (hashed when compared: the run did not record it)" if b and b.hashed_now \
                else ""
            rows.append(
                f"<tr><td>{label}</td><td><code>{_e(s.path)}</code></td><td>{_e(s.kind)} "
                f"{_e(s.name)}</td><td>{_e(b.name if b else 'none')}</td>"
                f"<td><code>{_e(b.binary_sha256 or '') if b else ''}</code>{_e(note)}</td>"
                f"<td><code>{_e(b.options if b else '')}</code></td>"
                f"<td>{_e('/'.join(sorted(s.clocks)))}</td><td class=\"num\">{len(s.runs)}</td>"
                f"</tr>")
    rows.append("</table>")
    if c.same_build:
        rows.append("<p>Both sides are <b>the same build</b>: in real time a flip between "
                    "them is flaky; in lockstep (exact runs) it is a change.</p>")
    return "".join(rows)


def _verdict_lines(r: CaseResult) -> str:
    lines = [f'<span class="fail">{_e(n)}</span>: {_e(d)}' for n, d in r.newly_failing.items()]
    lines += [f'<span class="pass">{_e(n)}</span> now passes (was: {_e(d)})'
              for n, d in r.newly_passing.items()]
    return "<br>".join(lines)


def _metric_lines(r: CaseResult, c: Comparison, only_flagged: bool = True) -> str:
    out = []
    for m in r.metrics:
        if only_flagged and not m.flag:
            continue
        metric = c.settings.metric(m.name)
        out.append(f"{_e(metric.label)}: {_change(m, metric)}")
    return "<br>".join(out)


def _reproduce(r: CaseResult) -> str:
    return (f"BASE: <code>{_e(r.reproduce_base)}</code><br>"
            f"CAND: <code>{_e(r.reproduce_cand)}</code>")


def _case_table(title: str, table_id: str, cases: list[CaseResult], c: Comparison,
                status: str) -> str:
    if not cases:
        return ""
    rows = [f"<h2 id=\"{table_id}\">{_e(title)} ({len(cases)})</h2><table id=\"{table_id}-"
            f"table\"><tr><th>case</th><th>what changed</th><th>verdicts</th>"
            f"<th>metrics past their thresholds</th><th>reproduce on each build</th></tr>"]
    for r in cases:
        rows.append(f'<tr class="{status}"><td><a id="{_anchor(r)}"></a>{_e(r.key.label())}'
                    f'</td><td>{_e(r.why)}</td><td>{_verdict_lines(r)}</td>'
                    f'<td>{_metric_lines(r, c)}</td><td>{_reproduce(r)}</td></tr>')
    rows.append("</table>")
    return "".join(rows)


def _flaky(cases: list[CaseResult]) -> str:
    if not cases:
        return ""
    rows = [f"<h2 id=\"flaky\">Flaky ({len(cases)})</h2><p>Real-time runs of one build "
            f"disagreed on these cases: the bench's timing decided, not the build. Never "
            f"counted as a regression or a fix; runs in lockstep are exact and never "
            f"flaky.</p><table id=\"flaky-table\"><tr><th>case</th><th>BASE</th><th>CAND</th>"
            f"<th>reproduce on each build</th></tr>"]
    for r in cases:
        b, cd = r.flaky_base, r.flaky_cand
        rows.append(f'<tr class="flaky"><td>{_e(r.key.label())}</td>'
                    f'<td>{_e(b.text() if b else "")}</td><td>{_e(cd.text() if cd else "")}'
                    f'</td><td>{_reproduce(r)}</td></tr>')
    rows.append("</table>")
    return "".join(rows)


def _other(title: str, table_id: str, cases: list[CaseResult]) -> str:
    if not cases:
        return ""
    rows = [f"<h2 id=\"{table_id}\">{_e(title)} ({len(cases)})</h2><table id=\"{table_id}-"
            f"table\"><tr><th>case</th><th>why</th></tr>"]
    rows += [f"<tr><td>{_e(r.key.label())}</td><td>{_e(r.why)}</td></tr>" for r in cases]
    rows.append("</table>")
    return "".join(rows)


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _factors(c: Comparison) -> str:
    if not c.factors:
        return ""
    head = (f"<h2 id=\"factors\">Failure rate per factor</h2><p>Failed runs over judged runs "
            f"(pass, fail and timing degraded, as in the campaign summary) on each side, 95% "
            f"Wilson intervals, and the two-sided p-value of Fisher's exact test of the "
            f"difference. A difference is <b>significant</b> when p &lt; {c.settings.alpha:g}"
            f" (each row tested on its own: among many rows a few can pass that level by "
            f"chance).</p>")
    rows = ["<table id=\"factor-table\"><tr><th>factor</th><th>level</th><th>BASE failed</th>"
            "<th>BASE rate (95% CI)</th><th>CAND failed</th><th>CAND rate (95% CI)</th>"
            "<th>p (Fisher)</th><th>difference</th></tr>"]
    for f in c.factors:
        verdict = (f'<span class="{f.direction}">significant: CAND fails '
                   f'{"more" if f.direction == "worse" else "less"}</span>' if f.significant
                   else '<span class="muted">not significant</span>')
        rows.append(
            f"<tr><td>{_e(f.factor)}</td><td>{_e(f.level)}</td>"
            f"<td class=\"num\">{f.base_failed}/{f.base_runs}</td>"
            f"<td class=\"num\">{_pct(f.base_rate)} ({_pct(f.base_ci[0])}-{_pct(f.base_ci[1])})"
            f"</td><td class=\"num\">{f.cand_failed}/{f.cand_runs}</td>"
            f"<td class=\"num\">{_pct(f.cand_rate)} ({_pct(f.cand_ci[0])}-{_pct(f.cand_ci[1])})"
            f"</td><td class=\"num\">{f.p_value:.3g}</td><td>{verdict}</td></tr>")
    rows.append("</table>")
    return head + "".join(rows) + _forest(c.factors)


def _forest(rows: list[FactorRow], width: int = 900) -> str:
    """Both sides' Wilson intervals per factor level, one line each (BASE grey, CAND red)."""
    left, right, top, row_h = 260, 30, 28, 22
    pw = width - left - right
    height = top + row_h * len(rows) + 34

    def px(u: float) -> float:
        return left + u * pw

    parts = [f'<svg class="chart" id="factor-intervals" xmlns="http://www.w3.org/2000/svg" '
             f'width="{width}" height="{height}" viewBox="0 0 {width} {height}" role="img" '
             f'aria-label="failure rate intervals">',
             f'<text x="{left}" y="15" class="title">Failure rate, 95% Wilson interval: BASE '
             f'(grey) and CAND (red)</text>',
             f'<rect x="{left}" y="{top}" width="{pw}" height="{row_h * len(rows)}" '
             f'class="plot"/>']
    for t in nice_ticks(0.0, 1.0, 6):
        x = px(t)
        parts.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{top}" y2="{top + row_h * len(rows)}"'
                     f' class="grid"/><text x="{x:.1f}" y="{top + row_h * len(rows) + 14}" '
                     f'class="xtick">{fmt(100 * t)}%</text>')
    for i, f in enumerate(rows):
        y = top + row_h * i + row_h / 2
        parts.append(f'<text x="{left - 6}" y="{y + 4:.1f}" class="ytick">{_e(f.factor)} = '
                     f'{_e(f.level)}{" *" if f.significant else ""}</text>')
        for (lo, hi), rate, css, dy in ((f.base_ci, f.base_rate, "base", -4),
                                        (f.cand_ci, f.cand_rate, "cand", 4)):
            yy = y + dy
            parts.append(f'<path d="M{px(lo):.1f},{yy:.1f}H{max(px(hi), px(lo) + 2):.1f}" '
                         f'class="series {css}" stroke-width="3" fill="none">'
                         f'<title>{"BASE" if css == "base" else "CAND"} {_pct(rate)} '
                         f'({_pct(lo)}-{_pct(hi)})</title></path>'
                         f'<circle cx="{px(rate):.1f}" cy="{yy:.1f}" r="3" '
                         f'fill="{"#757575" if css == "base" else "#d81b60"}"/>')
    parts.append(f'<text x="{left + pw / 2}" y="{height - 4}" class="xlabel">failure rate '
                 f'(* significant)</text></svg>')
    return "".join(parts)


def _dumbbell(metric: Metric, cases: list[tuple[CaseResult, MetricChange]],
              width: int = 900) -> str:
    """Each case's value on BASE (grey dot) and CAND (red dot), joined: which way it moved."""
    left, right, top, row_h = 260, 30, 28, 18
    pw = width - left - right
    values = [v for _, m in cases for v in (m.base, m.cand) if v is not None]
    lo, hi = min(values), max(values)
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    height = top + row_h * len(cases) + 34

    def px(v: float) -> float:
        return left + (v - lo) / (hi - lo) * pw

    unit = f" [{metric.unit}]" if metric.unit else ""
    parts = [f'<svg class="chart" id="metric-{_e(metric.name)}" xmlns="http://www.w3.org/2000/'
             f'svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" role="img" '
             f'aria-label="{_e(metric.label)}">',
             f'<text x="{left}" y="15" class="title">{_e(metric.label.capitalize())}{unit}: '
             f'BASE (grey) to CAND (red), largest changes first</text>',
             f'<rect x="{left}" y="{top}" width="{pw}" height="{row_h * len(cases)}" '
             f'class="plot"/>']
    for t in nice_ticks(lo, hi, 7):
        x = px(t)
        parts.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{top}" y2="{top + row_h * len(cases)}"'
                     f' class="grid"/><text x="{x:.1f}" y="{top + row_h * len(cases) + 14}" '
                     f'class="xtick">{fmt(t)}</text>')
    for i, (r, m) in enumerate(cases):
        y = top + row_h * i + row_h / 2
        css = f' class="{m.flag}"' if m.flag else ""
        parts.append(f'<text x="{left - 6}" y="{y + 4:.1f}" class="ytick"><tspan{css}>'
                     f'{_e(r.key.label()[:40])}</tspan></text>')
        if m.base is not None and m.cand is not None:
            parts.append(f'<path d="M{px(m.base):.1f},{y:.1f}H{px(m.cand) + 0.01:.1f}" '
                         f'class="series" stroke="#bbb" stroke-width="2" fill="none">'
                         f'<title>{_e(r.key.label())}: {_num(m.base, metric)} to '
                         f'{_num(m.cand, metric)}</title></path>')
        for v, colour in ((m.base, "#757575"), (m.cand, "#d81b60")):
            if v is not None:
                parts.append(f'<circle cx="{px(v):.1f}" cy="{y:.1f}" r="4" fill="{colour}"/>')
    parts.append(f'<text x="{left + pw / 2}" y="{height - 4}" class="xlabel">'
                 f'{_e(metric.label)}{unit}</text></svg>')
    return "".join(parts)


def _metric_charts(c: Comparison) -> str:
    both = [r for r in c.cases if r.base and r.cand]
    out = []
    for metric in c.settings.metrics:
        pairs = [(r, m) for r in both for m in r.metrics
                 if m.name == metric.name and (m.base is not None or m.cand is not None)]
        if not pairs:
            continue
        pairs.sort(key=lambda p: -abs(p[1].delta or 0.0))
        out.append(f"<div>{_dumbbell(metric, pairs[:MAX_CHART_CASES])}</div>")
        if len(pairs) > MAX_CHART_CASES:
            out.append(f'<p class="muted">{len(pairs) - MAX_CHART_CASES} cases with smaller '
                       f'changes of {_e(metric.label)} not drawn (all are in the table).</p>')
    if not out:
        return ""
    return "<h2 id=\"metric-charts\">Metrics, case by case</h2>" + "".join(out)


def _all_cases(c: Comparison) -> str:
    names = [m for m in c.settings.metrics]
    head = "".join(f"<th>{_e(m.label)}{' [' + _e(m.unit) + ']' if m.unit else ''}</th>"
                   for m in names)
    rows = [f"<h2 id=\"cases\">Every case ({len(c.cases)})</h2><table id=\"cases-table\"><tr>"
            f"<th>status</th><th>case</th>{head}</tr>"]
    for r in c.cases:
        css = _STATUS_CSS.get(r.status, "")
        cells = []
        for metric in names:
            m = next((x for x in r.metrics if x.name == metric.name), None)
            cells.append(f"<td class=\"num\">{_change(m, metric) if m else ''}</td>")
        rows.append(f'<tr class="{r.status.replace(" ", "-")}"><td><span class="{css}">'
                    f'{_e(r.status)}</span></td><td>{_e(r.key.label())}</td>{"".join(cells)}'
                    f'</tr>')
    rows.append("</table>")
    return "".join(rows)


def _settings(c: Comparison) -> str:
    rows = [f"<h2 id=\"settings\">Thresholds</h2><p>From: {_e(c.settings.source)}. A change "
            f"no larger than the threshold is noise; past it, it is flagged worse, better or "
            f"changed; a gated metric's worse change is a regression.</p><table id=\"thresholds\">"
            f"<tr><th>metric</th><th>threshold</th><th>worse when</th><th>gate</th></tr>"]
    for m in c.settings.metrics:
        rows.append(f"<tr><td>{_e(m.name)}</td><td class=\"num\">{m.threshold:g} {_e(m.unit)}"
                    f"</td><td>{_e(m.worse)}</td><td>{'yes' if m.gate else 'no'}</td></tr>")
    rows.append(f"</table><p>Significance level of the per-factor test: {c.settings.alpha:g}."
                f"</p>")
    if c.history_note:
        rows.append(f"<p>Flakiness also from: {_e(c.history_note)}.</p>")
    return "".join(rows)


def _title(base: Side, cand: Side) -> str:
    return f"hilbench compare: {base.path.resolve().name} (BASE) to {cand.path.resolve().name}" \
           f" (CAND)"


def render(c: Comparison) -> str:
    """The whole compare page."""
    counts = c.counts
    title = _title(c.base, c.cand)
    summary = ", ".join(f'<span class="{_STATUS_CSS.get(s, "")}">{n} {_e(s)}</span>'
                        for s, n in counts.items() if n)
    verdict = ('<span class="fail">REGRESSED</span>: exit status 1' if c.regressed else
               '<span class="pass">nothing regressed</span>: exit status 0')
    body = [f"<h1>{_e(title)}</h1>",
            f"<p>{verdict}. {len(c.cases)} cases: {summary}.</p>",
            _sides(c),
            _case_table("Regressions", "regressions", c.of(REGRESSED), c, "regressed"),
            _case_table("Fixes", "fixes", c.of(FIXED), c, "fixed"),
            _flaky(c.of(FLAKY)),
            _other("Inconclusive", "inconclusive", c.of(INCONCLUSIVE)),
            _other("Only in BASE", "only-base", c.of(ONLY_BASE)),
            _other("Only in CAND", "only-cand", c.of(ONLY_CAND)),
            _factors(c), _metric_charts(c), _all_cases(c), _settings(c)]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>"
            + "\n".join(p for p in body if p) + "</body></html>\n")


def write_page(c: Comparison, out_dir: Path) -> Path:
    """Write out_dir/compare.html atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / PAGE_FILE
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(render(c), encoding="utf-8")
    os.replace(tmp, path)
    return path
