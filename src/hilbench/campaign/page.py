"""campaign.html: one self-contained page (inline CSS, no scripts, works offline)."""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path

from hilbench.campaign.minimise import Minimised
from hilbench.campaign.summary import Rate, Summary

PAGE_FILE = "campaign.html"

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em;color:#222;max-width:1200px}
table{border-collapse:collapse;margin:0.5em 0 1.5em}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right;font-size:0.9em}
th{background:#f3f3f3} td.l,th.l{text-align:left}
.fail{color:#b00020;font-weight:600} .pass{color:#1b7a1b} .warn{color:#a06000}
code{background:#f5f5f5;padding:1px 4px;font-size:0.85em;word-break:break-all}
.bar{position:relative;width:160px;height:10px;background:#eee;display:inline-block}
.ci{position:absolute;top:0;height:10px;background:#f2a0a0}
.pt{position:absolute;top:-2px;width:2px;height:14px;background:#b00020}
.cell0{background:#fff3f3} .cellok{background:#f0fbf0} .cellf{background:#ffe0e0}
"""


def _e(x: object) -> str:
    return html.escape(str(x))


def _bar(r: Rate) -> str:
    lo, hi, p = (100 * v for v in (r.ci_low, r.ci_high, r.rate))
    return (f'<span class="bar"><span class="ci" style="left:{lo:.1f}%;width:{hi - lo:.1f}%">'
            f'</span><span class="pt" style="left:{p:.1f}%"></span></span>')


def _rates(s: Summary) -> str:
    rows = []
    for r in [s.overall, *s.rates]:
        rows.append(
            f"<tr><td class=l>{_e(r.factor)}</td><td class=l>{_e(r.level)}</td>"
            f"<td>{r.runs}</td><td>{r.passed}</td><td class={'fail' if r.failed else ''}>"
            f"{r.failed}</td><td class={'warn' if r.timing else ''}>{r.timing}</td>"
            f"<td>{r.crashed}</td><td>{100 * r.rate:.1f}%</td>"
            f"<td>{100 * r.ci_low:.1f}-{100 * r.ci_high:.1f}%</td><td>{_bar(r)}</td></tr>")
    return ("<table><tr><th class=l>factor</th><th class=l>level</th><th>runs</th><th>pass</th>"
            "<th>fail</th><th>timing degraded</th><th>crashed</th><th>failure rate</th>"
            "<th>95% Wilson CI</th><th></th></tr>" + "".join(rows) + "</table>")


def _coverage(s: Summary) -> str:
    cols = sorted({(c.scenario, c.driver) for c in s.coverage})
    faults = sorted({c.fault for c in s.coverage})
    cell = {(c.fault, c.scenario, c.driver): c for c in s.coverage}
    head = "".join(f"<th>{_e(sc)}<br>{_e(d)}</th>" for sc, d in cols)
    rows = []
    for f in faults:
        tds = []
        for sc, d in cols:
            c = cell.get((f, sc, d))
            if c is None:
                tds.append("<td class=cell0>-</td>")
                continue
            css = "cellf" if c.failed else ("cellok" if c.finished else "cell0")
            tds.append(f"<td class={css} title='planned / finished / fault exercised / "
                       f"failed'>{c.planned}/{c.finished}/{c.exercised}/{c.failed}</td>")
        rows.append(f"<tr><th class=l>{_e(f)}</th>{''.join(tds)}</tr>")
    return (f"<p>Each cell: planned / finished / fault exercised (its oracle saw it act) / "
            f"failed.</p><table><tr><th class=l>fault kind</th>{head}</tr>{''.join(rows)}"
            f"</table>")


def _link(out_dir: Path, run_dir: str) -> str:
    if not run_dir:
        return ""
    folder = Path(run_dir)
    # The bench's run dir is runs/<key>/runs/<scenario>-seed<N>; link the campaign run.
    top = folder.parents[1] if folder.parent.name == "runs" else folder
    rel = os.path.relpath(top, out_dir)
    links = [f'<a href="{_e(rel)}/">folder</a>']
    if (top / "report.html").exists():
        links.append(f'<a href="{_e(rel)}/report.html">report</a>')
    return " ".join(links)


def _failing(s: Summary, out_dir: Path) -> str:
    if not s.failing and not s.crashed:
        return "<p class=pass>No failing runs.</p>"
    rows = []
    for f in s.failing:
        why = "<br>".join(f"<b>{_e(v['name'])}</b>: {_e(v['detail'])}" for v in f.verdicts)
        css = "fail" if f.cls == "fail" else "warn"
        rows.append(f"<tr><td class='l {css}'>{_e(f.cls)}</td><td class=l>{_e(f.key)}</td>"
                    f"<td class=l>{_e(f.factors['fault'])}<br><code>{_e(f.fault_arg)}</code>"
                    f"</td><td class=l>{why}</td>"
                    f"<td class=l><code>{_e(f.reproduce)}</code></td>"
                    f"<td class=l>{_link(out_dir, f.run_dir)}</td></tr>")
    for c in s.crashed:
        rows.append(f"<tr><td class='l fail'>crashed</td><td class=l>{_e(c['key'])}</td>"
                    f"<td class=l>{_e(c['factors']['fault'])}</td>"
                    f"<td class=l><code>{_e(c['error'][:400])}</code></td><td></td>"
                    f"<td class=l>{_link(out_dir, str(out_dir / 'runs' / c['key']))}</td></tr>")
    return ("<table><tr><th class=l>class</th><th class=l>run</th><th class=l>fault</th>"
            "<th class=l>failed verdicts</th><th class=l>reproduce</th><th></th></tr>"
            + "".join(rows) + "</table>")


def _minimised(cases: Sequence[Minimised], out_dir: Path) -> str:
    if not cases:
        return "<p>No case minimised (hilbench campaign --minimise N).</p>"
    rows = []
    for m in cases:
        f = m.scenario_file
        link = f'<a href="{_e(os.path.relpath(f, out_dir))}">{_e(f.name)}</a>' if f else ""
        rows.append(f"<tr><td class=l>{_e(m.key)}</td><td class=l><code>{_e(m.original)}"
                    f"</code> for {m.original_duration:g} s</td><td class=l><code>{_e(m.fault)}"
                    f"</code> for {m.duration:g} s{'' if m.confirmed else ' (NOT confirmed)'}"
                    f"</td><td>{len(m.probes)}</td>"
                    f"<td class=l>{link}</td></tr>")
    return ("<table><tr><th class=l>run</th><th class=l>original fault</th>"
            "<th class=l>minimal fault still failing</th><th>probe runs</th>"
            "<th class=l>scenario file</th></tr>" + "".join(rows) + "</table>")


def render_page(s: Summary, out_dir: Path, minimised: Sequence[Minimised] = ()) -> str:
    """The campaign page as one HTML string."""
    c = s.counts
    over = s.overhead
    overhead = (f"; campaign overhead per run {over['mean_s']:.2f} s mean "
                f"(attempt time minus the run's wall time)" if over else "")
    return (
        f"<!doctype html><html><head><meta charset=utf-8><title>campaign {_e(s.name)}</title>"
        f"<style>{_CSS}</style></head><body><h1>Campaign {_e(s.name)}</h1>"
        f"<p>{s.finished} of {s.planned} planned runs finished: <span class=pass>{c['pass']} "
        f"passed</span>, <span class=fail>{c['fail']} failed</span>, <span class=warn>"
        f"{c['timing']} timing degraded only</span> (the bench fell behind real time; not a "
        f"controller failure), {c['crashed']} crashed the bench twice{overhead}.</p>"
        f"<h2>Failure rate per factor</h2>{_rates(s)}"
        f"<h2>Coverage: fault kind x scenario x driver</h2>{_coverage(s)}"
        f"<h2>Failing runs</h2>{_failing(s, out_dir)}"
        f"<h2>Minimised failing cases</h2>{_minimised(minimised, out_dir)}"
        f"</body></html>")


def write_page(s: Summary, out_dir: Path, minimised: Sequence[Minimised] = ()) -> Path:
    """Write campaign.html into the campaign's out dir."""
    path = out_dir / PAGE_FILE
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(render_page(s, out_dir, minimised), encoding="utf-8")
    os.replace(tmp, path)
    return path
