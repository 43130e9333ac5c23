"""report.html: one self-contained, offline page for an `--out` folder.

Everything is inline (CSS and SVG; no script, no fonts, no CDN), so the file can be mailed,
attached to a CI job or opened on an air-gapped bench PC. Sections:

* a table of runs, failures first, each failing verdict and the command that reruns it;
* for maze runs, our figures beside the paper's (V-B/C);
* per run, the trajectory from above coloured by speed (the paper's Fig. 9) with walls,
  obstacles and the chair's outline wherever it touched something, then time series of
  v_d / v_cmd / v, w_d / w_cmd / w, the nearest distance and the assist flags.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import gc
import itertools
import json
import math
import multiprocessing
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from html import escape
from pathlib import Path
from typing import Any

import numpy as np

from hilbench.recording.bus_log import BUS_LOG
from hilbench.recording.mcap_export import MCAP_NAME
from hilbench.reports import maze
from hilbench.reports.results import reproduce_command
from hilbench.reports.run_data import RunView, load_results, load_run
from hilbench.reports.svg import Series, colour_bar, colours, line_chart, star
from hilbench.world.geometry import Circle, Polygon, Segment

REPORT_NAME = "report.html"
#: The colour scale's top, as in the paper's Fig. 9.
V_MAX = 0.54
#: Most chair outlines drawn per run: one per touching episode start, then thinned.
MAX_OUTLINES = 40

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px;
color:#222;max-width:1100px}
h1{font-size:22px}h2{font-size:18px;margin-top:36px;border-bottom:1px solid #ccc}
h3{font-size:15px}
table{border-collapse:collapse;margin:8px 0;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#137333;font-weight:600}.fail{color:#b3261e;font-weight:600}
tr.failed td{background:#fdecea}
code{font-size:12px;background:#f5f5f5;padding:1px 3px;word-break:break-all}
.note{color:#8a5300}
svg .title{font-size:13px;font-weight:600}svg .plot{fill:#fff;stroke:#999}
svg .grid{stroke:#e4e4e4}svg .ytick{font-size:10px;text-anchor:end}
svg .xtick{font-size:10px;text-anchor:middle}svg .xlabel{font-size:11px;text-anchor:middle}
svg .ylabel{font-size:11px;text-anchor:middle}svg .legend{font-size:11px}
svg .wall{stroke:#2e9d3a;stroke-linecap:round}svg .obstacle{fill:#3b6fd6;opacity:.85}
svg .outline{fill:#e53935;fill-opacity:.12;stroke:#e53935;stroke-width:1}
svg .goal{fill:none;stroke:#2e9d3a;stroke-dasharray:4 3}
"""


def write_report(out_dir: Path, jobs: int | None = None,
                 built: Mapping[str, tuple[RunView, str]] | None = None) -> Path:
    """Read out_dir/results.json and the run recordings; write out_dir/report.html.

    The runs' recordings are read and their sections drawn by `jobs` worker processes, one
    run at a time each (default: one per core, never more than the runs; 1, or a single
    run: all in this process). `built`: sections `build_run_section` already made, by
    `record_key`; a run whose record is not among them is drawn here. The page is the
    same, byte for byte, however and wherever its sections were drawn.
    """
    out_dir = Path(out_dir)
    records = load_results(out_dir)
    with _no_cyclic_gc():
        ready = {i: built[key] for i, r in enumerate(records)
                 if built and (key := record_key(r)) in built}
        rest = [r for i, r in enumerate(records) if i not in ready]
        drawn = iter(_build_runs(rest, out_dir, jobs))
        runs = [ready[i] if i in ready else next(drawn) for i in range(len(records))]
        html = render([view for view, _ in runs],
                      title=f"hilbench report: {out_dir.resolve().name}",
                      sections=[section for _, section in runs])
    path = out_dir / REPORT_NAME
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(html, encoding="utf-8")
    tmp.replace(path)
    return path


def _build_runs(records: list[dict[str, Any]], out_dir: Path, jobs: int | None
                ) -> list[tuple[RunView, str]]:
    """(view, section HTML) of each run record, in order, by `jobs` worker processes (see
    write_report), forked so that they start at once with this process's imports. The views
    come without their time series, which only their sections draw (and which were most of
    what a worker sent back)."""
    from hilbench.run_pool import cores

    jobs = min(len(records), cores() if jobs is None else jobs)
    if jobs <= 1 or not _may_fork():
        return [_build_run(r, out_dir) for r in records]
    import hilbench.scenario  # noqa: F401  (load_run's import, done once before the fork)

    pool = concurrent.futures.ProcessPoolExecutor(
        jobs, mp_context=multiprocessing.get_context("fork"), initializer=_worker_init)
    try:
        return list(pool.map(_build_run_in_worker, records, itertools.repeat(out_dir)))
    except BrokenProcessPool as exc:
        # A worker died (killed, out of memory): one run at a time here still writes the page.
        print(f"hilbench: a report worker process died ({exc}); building the report in "
              "this process", file=sys.stderr)
        return [_build_run(r, out_dir) for r in records]
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _may_fork() -> bool:
    """Whether this process may fork workers: only while it has one thread. A fork copies
    a lock another thread holds as held for ever in the child (run_pool decides the same)."""
    return threading.active_count() == 1


@contextlib.contextmanager
def _no_cyclic_gc() -> Iterator[None]:
    """The cyclic garbage collector off for the block: a recording's samples are acyclic
    dicts and lists, and the collector scanning them again and again as they were read
    cost ~15% of the report's time."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _build_run(record: dict[str, Any], out_dir: Path) -> tuple[RunView, str]:
    view = load_run(record, out_dir)
    section = _run_section(view)
    view.series = {}
    return view, section


def _worker_init() -> None:
    # A terminal's Ctrl-C reaches the whole process group: the command stops, the workers
    # finish their run and are shut down with it (no traceback of theirs on the terminal).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    gc.disable()  # as in the main process; and a worker lives for one report


def record_key(record: dict[str, Any]) -> str:
    """What identifies a run record as results.json holds it (its JSON, keys sorted)."""
    return json.dumps(record, sort_keys=True)


def build_run_section(record: dict[str, Any], out_dir: Path) -> tuple[str, tuple[RunView, str]]:
    """(record_key, (view, section HTML)) of one run, drawn as write_report draws it, from
    the record as results.json holds it: made where the run ran, as soon as it ended, while
    other runs still go (`hilbench run` in worker processes)."""
    record = json.loads(json.dumps(record))
    with _no_cyclic_gc():
        return record_key(record), _build_run(record, Path(out_dir))


def _build_run_in_worker(record: dict[str, Any], out_dir: Path) -> tuple[RunView, str]:
    from hilbench.run_pool import _portable

    try:
        return _build_run(record, out_dir)
    except BaseException as exc:
        raise _portable(exc) from None


def _ordered(views: list[RunView]) -> list[int]:
    # Failures first; otherwise the order they ran in.
    return sorted(range(len(views)), key=lambda i: bool(views[i].record.get("passed")))


def render(views: list[RunView], title: str, sections: Sequence[str] | None = None) -> str:
    """The whole page for these runs; `sections`, if given, are the runs' sections already
    drawn (write_report's workers), in the order of `views`."""
    order = _ordered(views)
    ordered = [views[i] for i in order]
    failed = sum(1 for v in views if not v.record.get("passed"))
    body = [f"<h1>{escape(title)}</h1>",
            f'<p><span class="{"fail" if failed else "pass"}">{len(views) - failed} passed, '
            f'{failed} failed</span> of {len(views)} runs.</p>',
            _summary_table(ordered)]
    mazes = [v for v in views if maze.is_maze(v.record)]
    if mazes:
        body.append(_maze_section(mazes))
    body.extend(sections[i] if sections is not None else _run_section(views[i]) for i in order)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>"
            + "\n".join(body) + "</body></html>\n")


def _status(passed: bool) -> str:
    return '<span class="pass">PASS</span>' if passed else '<span class="fail">FAIL</span>'


def _summary_table(views: list[RunView]) -> str:
    rows = ["<h2>Runs</h2><table id=\"runs\"><tr><th>result</th><th>scenario</th><th>seed</th>"
            "<th>verdicts</th><th>reproduce</th></tr>"]
    for v in views:
        r = v.record
        bad = [x for x in r["verdicts"] if not x["passed"]]
        verdicts = ("<br>".join(f'<span class="fail">{escape(x["name"])}</span>: '
                                f'{escape(x["detail"])}' for x in bad)
                    if bad else f"all {len(r['verdicts'])} passed")
        rows.append(
            f'<tr class="{"passed" if r["passed"] else "failed"}"><td>{_status(r["passed"])}</td>'
            f'<td><a href="#{v.anchor}">{escape(r["scenario"])}</a></td>'
            f'<td class="num">{r["seed"]}</td><td>{verdicts}</td>'
            f'<td><code>{escape(reproduce_command(r))}</code></td></tr>')
    rows.append("</table>")
    return "".join(rows)


def _num(value: float | None, digits: int = 1, unit: str = "") -> str:
    if value is None:
        return "&ndash;"
    return f"{value:.{digits}f}{unit}"


def _maze_section(views: list[RunView]) -> str:
    figs = [maze.figures(v.record, [t for t, _ in v.contacts] if v.run_dir else None)
            for v in views]
    head = ("<h2 id=\"maze\">Manoeuvrability maze (paper V-B)</h2>"
            "<table id=\"maze-figures\"><tr><th>trial</th><th>seed</th><th>completion [s]</th>"
            "<th>collisions</th><th>min clearance [m]</th><th>path length [m]</th>"
            "<th>longitudinal assist [s]</th><th>lateral assist [s]</th></tr>")
    rows = [head]
    for f in figs:
        rows.append(f"<tr><td>{escape(f.scenario)}</td><td class=\"num\">{f.seed}</td>"
                    f"<td class=\"num\">{_num(f.completion_s)}"
                    f"{'' if f.completion_s is not None else ' (not reached)'}</td>"
                    f"<td class=\"num\">{f.collisions}</td>"
                    f"<td class=\"num\">{_num(f.min_clearance_m, 3)}</td>"
                    f"<td class=\"num\">{_num(f.path_length_m, 2)}</td>"
                    f"<td class=\"num\">{_num(f.longitudinal_assist_s)}</td>"
                    f"<td class=\"num\">{_num(f.lateral_assist_s)}</td></tr>")
    mc = maze.mean([f.completion_s for f in figs])
    rows.append(
        f"<tr><th>ours: mean of {len(figs)}</th><td></td><td class=\"num\">{_num(mc)}</td>"
        f"<td class=\"num\">{sum(f.collisions for f in figs)} in total</td>"
        f"<td class=\"num\">{_num(min((f.min_clearance_m for f in figs if f.min_clearance_m is not None), default=None), 3)} (lowest)</td>"  # noqa: E501
        f"<td class=\"num\">{_num(maze.mean([f.path_length_m for f in figs]), 2)}</td>"
        f"<td class=\"num\">{_num(maze.mean([f.longitudinal_assist_s for f in figs]))}</td>"
        f"<td class=\"num\">{_num(maze.mean([f.lateral_assist_s for f in figs]))}</td></tr>")
    rows.append(
        f"<tr><th>paper (3 trials, Unity3D)</th><td></td>"
        f"<td class=\"num\">{maze.PAPER_MEAN_COMPLETION_S}</td>"
        f"<td class=\"num\">{maze.PAPER_COLLISIONS}</td>"
        "<td>not reported</td><td>not reported</td><td>not reported</td>"
        "<td>not reported</td></tr></table>")
    drawable = [v for v in views if v.pose and v.obstacles]
    if drawable:
        title = f"All {len(drawable)} trials (as Fig. 9)" if len(drawable) > 1 else "The trial"
        rows.append(trajectory_svg(drawable[0], overlay=drawable, svg_id="traj-maze-trials",
                                   title=title))
    rows.append("<p>The paper gives only its maze's picture (Fig. 8), not its dimensions; our "
                "maze (src/hilbench/scenarios/maze/README.md) is a reconstruction, so completion "
                "times compare in kind, not to the second. Completion is the sim time at which "
                "the chair's centre first reaches the goal disc.</p>")
    return "".join(rows)


def _run_section(v: RunView) -> str:
    r = v.record
    parts = [f'<h2 id="{v.anchor}">{_status(r["passed"])} {escape(r["scenario"])} '
             f'(seed {r["seed"]})</h2>',
             f"<p>DUT <code>{escape(str(r.get('dut', '')))}</code>; sim "
             f"{_num(r.get('sim_s'))} s in {_num(r.get('wall_s'))} s wall "
             f"(ended: {escape(str(r.get('ended', 'duration reached')))}); run "
             f"<code>{escape(str(r.get('run_id', '')))}</code>.</p>"]
    if not r["passed"]:
        parts.append(f"<p>Reproduce: <code>{escape(reproduce_command(r))}</code></p>")
    parts.append("<table class=\"verdicts\"><tr><th>verdict</th><th>result</th>"
                 "<th>detail</th></tr>")
    for x in sorted(r["verdicts"], key=lambda x: x["passed"]):
        parts.append(f"<tr><td>{escape(x['name'])}</td><td>{_status(x['passed'])}</td>"
                     f"<td>{escape(x['detail'])}</td></tr>")
    parts.append("</table>")
    metrics = r.get("metrics") or {}
    shown = {k: val for k, val in metrics.items() if isinstance(val, int | float)}
    if shown:
        parts.append("<p>" + "; ".join(f"{escape(k)} = {val:g}" for k, val in shown.items())
                     + "</p>")
    files = _recording_links(v)
    if files:
        parts.append(f"<p>Recordings: {files}</p>")
    for note in (v.scenario_note, v.recording_note):
        if note:
            parts.append(f'<p class="note">{escape(note)}</p>')
    if v.pose or v.obstacles:
        parts.append(trajectory_svg(v))
    if v.series:
        parts.append(_time_series(v))
    return "<section>" + "".join(parts) + "</section>"


#: Files of a run folder worth opening in other tools, and what opens them.
RECORDING_FILES = ((MCAP_NAME, "Foxglove"), ("can.log", "candump log: canplayer, SavvyCAN"),
                   ("ultrasonic.tlog", "MAVLink: mavlogdump.py, QGroundControl"),
                   ("bus.jsonl", "every bus sample"), ("dut.stdout", "DUT output"),
                   ("dut.stderr", "DUT errors"))


def _recording_links(v: RunView) -> str:
    # Relative links, so the folder can move; links are not fetched when the page loads.
    if v.run_dir is None:
        return ""
    links = []
    for name, what in RECORDING_FILES:
        if (v.run_dir / name).is_file():
            href = f"runs/{v.run_dir.name}/{name}"
            links.append(f'<a href="{escape(href)}">{escape(name)}</a> ({escape(what)})')
        elif name == MCAP_NAME and (v.run_dir / BUS_LOG).is_file():
            links.append(f"{name} ({escape(what)}): not written yet, "
                         "<code>hilbench report</code> on this folder makes it")
    return ", ".join(links)


def _bounds(v: RunView, poses: list[list[tuple[float, float, float, float]]]
            ) -> tuple[float, float, float, float]:
    xs: list[float] = [p[1] for pose in poses for p in pose]
    ys: list[float] = [p[2] for pose in poses for p in pose]
    for o in v.obstacles:
        if isinstance(o, Circle):
            xs += [o.x - o.radius, o.x + o.radius]
            ys += [o.y - o.radius, o.y + o.radius]
        elif isinstance(o, Segment):
            h = o.thickness / 2
            xs += [o.x0 - h, o.x1 + h, o.x0 + h, o.x1 - h]
            ys += [o.y0 - h, o.y1 + h, o.y0 + h, o.y1 - h]
        elif isinstance(o, Polygon):
            xs += [p[0] for p in o.points]
            ys += [p[1] for p in o.points]
    for x, y in ([v.start] if v.start else []) + ([v.goal[:2]] if v.goal else []):
        xs.append(x)
        ys.append(y)
    if not xs:
        return -1.0, 1.0, -1.0, 1.0
    pad = 0.3
    return min(xs) - pad, max(xs) + pad, min(ys) - pad, max(ys) + pad


def trajectory_svg(v: RunView, width: int = 900, overlay: list[RunView] | None = None,
                   svg_id: str = "", title: str = "") -> str:
    """The run seen from above: path coloured by speed, world, contact outlines (Fig. 9).

    `overlay` draws the paths and contacts of several runs of the same world in one
    picture (the paper's Fig. 9 shows its three maze trials so); `v` supplies the world.
    """
    runs = overlay if overlay else [v]
    poses = [r.pose for r in runs]
    contacts = [c for r in runs for c in r.contacts]
    x0, x1, y0, y1 = _bounds(v, poses)
    left, top, right, bottom = 50, 24, 90, 36
    plot_w = width - left - right
    scale = plot_w / (x1 - x0)
    plot_h = max(120.0, (y1 - y0) * scale)
    if (y1 - y0) * scale > 700:  # a tall world: fit the height instead
        scale = 700 / (y1 - y0)
        plot_h = 700.0
    height = round(top + plot_h + bottom)

    def px(x: float) -> float:
        return left + (x - x0) * scale

    def py(y: float) -> float:
        return top + (y1 - y) * scale

    parts = [f'<svg class="trajectory" id="{escape(svg_id or "traj-" + v.anchor)}" '
             f'xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}" role="img" aria-label="trajectory">',
             f'<text x="{left}" y="15" class="title">{escape(title or "Trajectory")} from '
             f'above, coloured by v (0 to {V_MAX} m/s); red outlines: the chair touching</text>',
             f'<rect x="{left}" y="{top}" width="{(x1 - x0) * scale:.1f}" height="{plot_h:.1f}" '
             f'class="plot"/>']
    for o in v.obstacles:
        name = escape(getattr(o, "name", "") or type(o).__name__)
        if isinstance(o, Circle):
            parts.append(f'<circle cx="{px(o.x):.1f}" cy="{py(o.y):.1f}" '
                         f'r="{o.radius * scale:.1f}" class="obstacle"><title>{name}</title>'
                         f'</circle>')
        elif isinstance(o, Segment):
            sw = max(o.thickness * scale, 2.0)
            parts.append(f'<line x1="{px(o.x0):.1f}" y1="{py(o.y0):.1f}" x2="{px(o.x1):.1f}" '
                         f'y2="{py(o.y1):.1f}" stroke-width="{sw:.1f}" class="wall">'
                         f'<title>{name}</title></line>')
        elif isinstance(o, Polygon):
            pts = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in o.points)
            parts.append(f'<polygon points="{pts}" class="obstacle"><title>{name}</title>'
                         f'</polygon>')
    if v.goal:
        gx, gy, gr = v.goal
        parts.append(f'<circle cx="{px(gx):.1f}" cy="{py(gy):.1f}" r="{gr * scale:.1f}" '
                     f'class="goal"><title>goal</title></circle>')
        parts.append(star(px(gx), py(gy), 9, "#2e9d3a", "goal"))
    for _t, outline in _thin_outlines(sorted(contacts, key=lambda c: c[0])):
        pts = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in outline)
        parts.append(f'<polygon points="{pts}" class="outline"><title>contact at '
                     f't={_t:.2f} s</title></polygon>')
    drawn_with = (left, top, x0, y1, scale)
    for r in runs:  # (the overlay draws each run as its own section did: drawn once)
        path = r.speed_paths.get(drawn_with)
        if path is None:
            path = r.speed_paths[drawn_with] = _speed_path(r.pose, px, py)
        parts.append(path)
    if v.start:
        parts.append(star(px(v.start[0]), py(v.start[1]), 9, "#f4c20d", "start"))
    for t in _ticks_m(x0, x1):
        parts.append(f'<text x="{px(t):.1f}" y="{top + plot_h + 14:.1f}" class="xtick">'
                     f'{t:g}</text>')
    for t in _ticks_m(y0, y1):
        parts.append(f'<text x="{left - 6}" y="{py(t) + 4:.1f}" class="ytick">{t:g}</text>')
    parts.append(f'<text x="{left + plot_w / 2}" y="{height - 4}" class="xlabel">x [m]</text>')
    parts.append(f'<text transform="translate(14 {top + plot_h / 2}) rotate(-90)" '
                 f'class="ylabel">y [m]</text>')
    parts.append(colour_bar(left + (x1 - x0) * scale + 14, top, min(plot_h, 260), 0.0, V_MAX,
                            "v [m/s]"))
    parts.append("</svg>")
    return "".join(parts)


def _ticks_m(lo: float, hi: float) -> list[float]:
    span = hi - lo
    step = next(s for s in (0.5, 1, 2, 5, 10, 20, 50, 100) if span / s <= 14)
    first = math.ceil(lo / step) * step
    return [first + k * step for k in range(int((hi - first) / step) + 1)]


def _thin_outlines(contacts: list[tuple[float, list[list[float]]]]
                   ) -> list[tuple[float, list[list[float]]]]:
    # Every episode's first touch, then evenly spaced others, up to MAX_OUTLINES in all.
    if len(contacts) <= MAX_OUTLINES:
        return contacts
    firsts = [c for i, c in enumerate(contacts)
              if i == 0 or c[0] - contacts[i - 1][0] > maze.EPISODE_GAP_S]
    room = max(MAX_OUTLINES - len(firsts), 0)
    step = max(len(contacts) // max(room, 1), 1)
    chosen = {id(c): c for c in firsts[:MAX_OUTLINES]}
    for c in contacts[::step][:room]:
        chosen[id(c)] = c
    return sorted(chosen.values(), key=lambda c: c[0])


def _speed_path(pose: list[tuple[float, float, float, float]],
                px: Callable[[np.ndarray], np.ndarray],
                py: Callable[[np.ndarray], np.ndarray]) -> str:
    """The centre's path as short segments coloured by speed, merged while colour holds;
    px and py map arrays of metres to pixels."""
    if len(pose) < 2:
        return ""
    xs = px(np.array([p[1] for p in pose], dtype=float)).tolist()
    ys = py(np.array([p[2] for p in pose], dtype=float)).tolist()
    pts = [f"{x:.1f},{y:.1f}" for x, y in zip(xs, ys, strict=True)]
    # Segment k, from point k to k + 1, takes the colour of the speed at its start.
    strokes = colours(np.abs(np.array([p[3] for p in pose[:-1]], dtype=float)) / V_MAX)
    out = ['<g class="path" stroke-width="3" stroke-linecap="round" fill="none">']
    first = 0  # the first segment of the run of one colour being drawn
    for k in range(1, len(strokes) + 1):
        if k == len(strokes) or strokes[k] != strokes[first]:
            out.append(f'<polyline points="{" ".join(pts[first:k + 1])}" '
                       f'stroke="{strokes[first]}"/>')
            first = k
    out.append("</g>")
    return "".join(out)


def _time_series(v: RunView) -> str:
    s = v.series
    t_end = max((p[0] for p in s.get("v", []) + s.get("v_d", [])), default=1.0)
    xr = (0.0, max(t_end, 1e-3))
    anchor = v.anchor
    charts = [
        line_chart("Linear velocity", [
            Series("v_d demand", s.get("v_d", []), "#9e9e9e", width=2.5),
            Series("v_cmd command", s.get("v_cmd", []), "#1e88e5", step=True),
            Series("v actual", s.get("v", []), "#d81b60")],
            y_label="v [m/s]", x_range=xr, chart_id=f"{anchor}-v"),
        line_chart("Angular velocity", [
            Series("w_d demand", s.get("w_d", []), "#9e9e9e", width=2.5),
            Series("w_cmd command", s.get("w_cmd", []), "#1e88e5", step=True),
            Series("w actual", s.get("w", []), "#d81b60")],
            y_label="w [rad/s]", x_range=xr, chart_id=f"{anchor}-w"),
        line_chart("Nearest obstacle", [
            Series("nearest_d (DUT)", s.get("nearest_d", []), "#1e88e5", step=True),
            Series("clearance (bench)", s.get("clearance", []), "#43a047")],
            y_label="distance [m]", x_range=xr, chart_id=f"{anchor}-d"),
        line_chart("Assist flags (MOTOR_COMMAND)", [
            Series("longitudinal", _offset(s.get("longitudinal_assist", []), 2.4),
                   "#fb8c00", step=True),
            Series("lateral", _offset(s.get("lateral_assist", []), 1.2), "#8e24aa", step=True),
            Series("safe stop", s.get("safe_stop", []), "#e53935", step=True)],
            y_label="high = on", x_range=xr, y_range=(-0.2, 3.6), height=170,
            chart_id=f"{anchor}-flags",
            y_ticks=[(0.0, "stop"), (1.2, "lat"), (2.4, "long")]),
    ]
    return "".join(f"<div>{c}</div>" for c in charts)


def _offset(points: list[tuple[float, float | None]], dy: float) -> list[tuple[float,
                                                                             float | None]]:
    # Stacked flags: each on its own 0/1 band so they never hide each other.
    return [(t, None if val is None else val + dy) for t, val in points]

