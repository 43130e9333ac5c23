"""report.html: content from real runs, offline by construction, and as Chromium renders it."""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import shutil
import subprocess
import threading
from html import escape as html_escape
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recorded_runs import records
from support import HILBENCH, REPO_ROOT

from hilbench.reports import html as html_module
from hilbench.reports import maze, svg
from hilbench.reports.headless import check_page, find_chromium
from hilbench.reports.html import render, write_report
from hilbench.reports.outdir import finish_out_dir
from hilbench.reports.results import reproduce_command
from hilbench.reports.run_data import RunView


@pytest.fixture(scope="module")
def report(runs_out: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "out"
    shutil.copytree(runs_out, out)
    return write_report(out)


# --- content ------------------------------------------------------------------------------

@pytest.mark.slow
def test_failures_come_first_with_the_command_that_reproduces_them(report: Path) -> None:
    html = report.read_text()
    table = html[html.index('id="runs"'):html.index("</table>", html.index('id="runs"'))]
    rows = re.findall(r"<tr class=\"(passed|failed)\">.*?<a href=\"#[^\"]+\">([^<]+)</a>",
                      table)
    runs = records(report.parent)
    expected = sorted(runs.values(), key=lambda r: r["passed"])
    assert [name for _, name in rows] == [r["scenario"] for r in expected]
    assert [state for state, _ in rows] == ["passed" if r["passed"] else "failed"
                                            for r in expected]
    assert ("failed", "crash") in rows
    crash = runs["crash"]
    from html import escape

    assert escape(reproduce_command(crash)) in table
    assert "COLLISION at t=" in table


@pytest.mark.slow
def test_each_run_has_trajectory_and_the_four_time_series(report: Path) -> None:
    html = report.read_text()
    for name in ("crash", "slalom"):
        anchor = f"run-{name}-seed{records(report.parent)[name]['seed']}"
        assert f'id="traj-{anchor}"' in html
        for chart in ("v", "w", "d", "flags"):
            assert f'id="{anchor}-{chart}"' in html
    crash = html[html.index('id="traj-run-crash'):]
    crash = crash[:crash.index("</svg>")]
    assert 'class="outline"' in crash  # the chair drawn where it touched the cylinder
    assert crash.count('class="obstacle"') == 1
    slalom = html[html.index('id="traj-run-slalom'):]
    slalom = slalom[:slalom.index("</svg>")]
    assert 'class="outline"' not in slalom
    assert slalom.count('class="wall"') == 2


@pytest.mark.slow
def test_trajectory_colour_follows_the_recorded_speed(report: Path) -> None:
    # The slowest and fastest recorded speeds must both appear as path colours.
    run = records(report.parent)["slalom"]
    speeds = [json.loads(line)["p"]["v"] for line in
              (report.parent / "runs" / Path(run["run_dir"]).name / "bus.jsonl").open()
              if '"plant/state"' in line]
    html = report.read_text()
    part = html[html.index('id="traj-run-slalom'):]
    part = part[:part.index("</svg>")]
    strokes = set(re.findall(r'<polyline points="[^"]+" stroke="(#[0-9a-f]{6})"', part))
    assert svg.colour(min(abs(v) for v in speeds) / 0.54) in strokes
    assert svg.colour(max(abs(v) for v in speeds) / 0.54) in strokes


@pytest.mark.slow
def test_the_page_needs_nothing_from_outside(report: Path) -> None:
    html = report.read_text()
    assert "<script" not in html and "<link" not in html and "src=" not in html
    assert "@import" not in html and "url(http" not in html
    urls = set(re.findall(r"https?://[^\s\"'<>]+", html))
    assert urls <= {"http://www.w3.org/2000/svg"}  # the SVG namespace name, never fetched


# --- built by worker processes, read sparingly ---------------------------------------------

@pytest.fixture
def may_fork(monkeypatch: pytest.MonkeyPatch) -> None:
    """Workers even in this test process, which earlier tests may have left threads in."""
    monkeypatch.setattr(html_module, "_may_fork", lambda: True)


@pytest.mark.slow
def test_a_report_built_by_worker_processes_is_the_serial_one_byte_for_byte(
        runs_out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, may_fork: None) -> None:
    out = tmp_path / "out"
    shutil.copytree(runs_out, out)
    serial = write_report(out, jobs=1).read_bytes()
    builders = tmp_path / "builders"
    build = html_module._build_run

    def noting_the_process(record: dict, out_dir: Path) -> tuple:
        with builders.open("a") as f:
            f.write(f"{os.getpid()}\n")
        return build(record, out_dir)

    monkeypatch.setattr(html_module, "_build_run", noting_the_process)
    assert write_report(out, jobs=2).read_bytes() == serial
    pids = builders.read_text().split()
    assert len(pids) == len(records(out)) == 2 and str(os.getpid()) not in pids


def test_sections_drawn_where_the_runs_ran_make_the_same_page(
        runs_out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from hilbench.reports.outdir import finish_run
    from hilbench.reports.run_data import load_results

    out = tmp_path / "out"
    shutil.copytree(runs_out, out)
    serial = write_report(out, jobs=1).read_bytes()
    built = dict(finish_run(r, out) for r in load_results(out))
    assert len(built) == len(records(out)) == 2
    drawn_here = []
    build = html_module._build_run

    def noting(record: dict, out_dir: Path) -> tuple:
        drawn_here.append(record["scenario"])
        return build(record, out_dir)

    monkeypatch.setattr(html_module, "_build_run", noting)
    assert write_report(out, jobs=1, built=built).read_bytes() == serial
    assert drawn_here == []
    # A record that is not the one a section was drawn from is drawn afresh.
    first = load_results(out)[0]
    stale = {k: v for k, v in built.items() if json.loads(k)["scenario"] != first["scenario"]}
    stale[html_module.record_key({**first, "passed": not first["passed"]})] = built[
        html_module.record_key(first)]
    assert write_report(out, jobs=1, built=stale).read_bytes() == serial
    assert drawn_here == [first["scenario"]]


def test_a_process_with_other_threads_builds_the_report_itself(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = _two_runs_without_recordings(tmp_path)
    serial = write_report(out, jobs=1).read_bytes()
    builders: list[int] = []
    build = html_module._build_run

    def noting_the_process(record: dict, out_dir: Path) -> tuple:
        builders.append(os.getpid())  # a worker's list would stay in the worker
        return build(record, out_dir)

    monkeypatch.setattr(html_module, "_build_run", noting_the_process)
    release = threading.Event()
    other = threading.Thread(target=release.wait, daemon=True)
    other.start()
    try:
        assert write_report(out, jobs=2).read_bytes() == serial
    finally:
        release.set()
        other.join()
    assert builders == [os.getpid()] * 2


def _insert_line(run: Path, line: str) -> int:
    """Put `line` into the middle of run/bus.jsonl; its line number."""
    lines = (run / "bus.jsonl").read_text().splitlines(keepends=True)
    at = len(lines) // 2
    (run / "bus.jsonl").write_text("".join([*lines[:at], line, *lines[at:]]))
    return at + 1


@pytest.mark.slow
def test_the_report_skips_unused_keys_unparsed_and_names_a_bad_line_of_a_used_one(
        runs_out: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(runs_out, out)
    page = write_report(out, jobs=1).read_bytes()
    run = out / "runs" / Path(records(out)["slalom"]["run_dir"]).name
    original = (run / "bus.jsonl").read_text()
    _insert_line(run, '{"key":"sonar/scan","p":{"t":1.0,"d":[0.5,\n')  # never drawn
    assert write_report(out, jobs=1).read_bytes() == page
    (run / "bus.jsonl").write_text(original)
    n = _insert_line(run, '{"key":"plant/state","p":{"t":1.0,"x":\n')
    html = write_report(out, jobs=1).read_text()
    assert f"recording unreadable: {run / 'bus.jsonl'}:{n}: not a recorder line" in html
    (run / "bus.jsonl").write_text(original)
    _insert_line(run, '{"key":"plant/state","p":{"t":1.0}}\n')  # well formed, lacks x
    html = write_report(out, jobs=2).read_text()
    assert html_escape(f"recording unreadable: {run / 'bus.jsonl'}: a sample lacks the field 'x' "
                  "the report draws") in html


def _two_runs_without_recordings(tmp_path: Path) -> Path:
    runs = [_maze_record(f"lost{k}", None, 0.5) for k in (1, 2)]
    (tmp_path / "results.json").write_text(json.dumps({"version": 1, "runs": runs}))
    return tmp_path


def test_an_error_in_a_report_worker_is_the_one_line_report_not_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], may_fork: None) -> None:
    out = _two_runs_without_recordings(tmp_path)
    parent = os.getpid()
    build = html_module._build_run

    def failing_in_a_worker(record: dict, out_dir: Path) -> tuple:
        if os.getpid() != parent:
            raise OSError(f"{out_dir}/runs: cannot read it (a disk error)")
        return build(record, out_dir)

    monkeypatch.setattr(html_module, "_build_run", failing_in_a_worker)
    monkeypatch.setattr("hilbench.run_pool.cores", lambda: 2)
    assert finish_out_dir(out) is None
    err = capsys.readouterr().err
    assert err.startswith("hilbench: report not written: ") and "a disk error" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (out / "report.html").exists()


def test_a_report_worker_that_dies_leaves_the_report_to_this_process(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str], may_fork: None) -> None:
    out = _two_runs_without_recordings(tmp_path)
    serial = write_report(out, jobs=1).read_bytes()
    parent = os.getpid()
    build = html_module._build_run

    def dying_in_a_worker(record: dict, out_dir: Path) -> tuple:
        if os.getpid() != parent:
            os._exit(9)  # as if killed
        return build(record, out_dir)

    monkeypatch.setattr(html_module, "_build_run", dying_in_a_worker)
    assert write_report(out, jobs=2).read_bytes() == serial
    assert "a report worker process died" in capsys.readouterr().err


# --- in a browser -------------------------------------------------------------------------

needs_chromium = pytest.mark.skipif(find_chromium() is None,
                                    reason="no Chromium (scripts/setup.sh installs it)")


@pytest.mark.slow
@needs_chromium
def test_chromium_loads_it_without_errors_and_draws_every_plot(report: Path) -> None:
    shot = report.with_name("report.png")
    page = check_page(report, screenshot=shot)
    assert page.console_errors == []
    assert page.resources == []
    assert page.table_rows == 3  # header + two runs
    charts = [s for s in page.svgs if s["cls"] == "chart"]
    trajectories = [s for s in page.svgs if s["cls"] == "trajectory"]
    assert len(charts) == 8 and len(trajectories) == 2
    for s in charts + trajectories:
        assert s["w"] > 100 and s["h"] > 100, s
        assert s["drawn"] >= 1 and s["length"] > 50, s
    assert shot.stat().st_size > 20_000  # a blank page compresses to a few kB


def test_chromium_reports_errors_it_sees(tmp_path: Path) -> None:
    # The checker must be able to fail: a page that throws and fetches something.
    if find_chromium() is None:
        pytest.skip("no Chromium")
    bad = tmp_path / "bad.html"
    bad.write_text("<html><body><img src='missing.png'><script>throw new Error('boom')"
                   "</script></body></html>")
    page = check_page(bad)
    assert any("boom" in e for e in page.console_errors)
    assert any(r.endswith("missing.png") for r in page.resources)


# --- CLI ----------------------------------------------------------------------------------

@pytest.mark.slow
def test_hilbench_report_rebuilds_report_and_recordings(runs_out: Path,
                                                        tmp_path: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(runs_out, out)
    done = subprocess.run([*HILBENCH, "report", str(out)], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (out / "report.html").is_file()
    for run in (out / "runs").iterdir():
        assert (run / "bus.mcap").is_file() and (run / "ultrasonic.tlog").is_file()


def test_hilbench_report_on_a_folder_without_results_exits_2(tmp_path: Path) -> None:
    done = subprocess.run([*HILBENCH, "report", str(tmp_path)], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "results.json" in done.stderr


def test_bad_results_file_names_the_file(tmp_path: Path) -> None:
    (tmp_path / "results.json").write_text('{"version": 1, "runs": [{"scenario": "x"}]}')
    with pytest.raises(ValueError, match=r"results.json: runs\[0\] lacks seed"):
        write_report(tmp_path)


# --- maze figures -------------------------------------------------------------------------

def _maze_record(name: str, t_goal: float | None, clearance: float) -> dict:
    goal = ({"name": "goal", "passed": True, "detail": "", "data": {"t": t_goal}}
            if t_goal is not None else
            {"name": "goal", "passed": False, "detail": "not reached", "data": {}})
    return {"scenario": name, "scenario_path": f"src/hilbench/scenarios/maze/{name}.toml",
            "seed": 1, "dut": "x", "run_id": "r", "run_dir": "/nonexistent/" + name,
            "passed": t_goal is not None, "metrics": {
                "path_length_m": 27.0, "min_clearance_m": clearance,
                "longitudinal_assist_s": 1.0, "lateral_assist_s": 19.0},
            "verdicts": [goal, {"name": "collision", "passed": True, "detail": "", "data": {}}]}


def test_maze_table_sets_our_figures_beside_the_papers() -> None:
    views = [RunView(record=_maze_record(f"maze-trial{i}", t, c), run_dir=None)
             for i, (t, c) in enumerate(((60.0, 0.7), (62.0, 0.6), (64.0, 0.8)), 1)]
    html = render(views, "t")
    table = html[html.index('id="maze-figures"'):]
    table = table[:table.index("</table>")]
    assert "97.8" in table  # the paper's mean completion
    assert re.search(r"ours: mean of 3</th><td></td><td class=\"num\">62.0<", table)
    assert "0.600 (lowest)" in table


def _drawn_trials() -> list[RunView]:
    from hilbench.world.geometry import Circle

    views = []
    for k in range(3):
        # Trials of different lengths: the overlay's scale is the longest one's, so only
        # that trial's own path may stand in for its overlay path.
        pose = [(i * 0.01, 0.02 * i * (1 + k), math.sin(i / 50 + k),
                 0.5 * abs(math.sin(i / 30))) for i in range(800)]
        views.append(RunView(record=_maze_record(f"maze-trial{k + 1}", 60.0, 0.5),
                             run_dir=None, pose=pose, obstacles=(Circle(8.0, 0.0, 0.5),)))
    return views


def test_the_maze_overlay_reuses_a_trials_own_path_only_where_it_is_the_same_picture() -> None:
    fresh = render(_drawn_trials(), "t")
    drawn = _drawn_trials()
    sections = [html_module._run_section(v) for v in drawn]  # each trial's own path
    assert render(drawn, "t", sections) == fresh
    assert [len(v.speed_paths) for v in drawn] == [2, 2, 1]  # the longest: one mapping
    assert fresh.count('<g class="path"') == 6  # 3 in the overlay, 1 in each section


def test_maze_mean_is_withheld_when_a_trial_never_finished() -> None:
    views = [RunView(record=_maze_record("maze-trial1", 60.0, 0.7), run_dir=None),
             RunView(record=_maze_record("maze-trial2", None, 0.7), run_dir=None)]
    html = render(views, "t")
    assert "(not reached)" in html
    assert re.search(r"ours: mean of 2</th><td></td><td class=\"num\">&ndash;<", html)


def test_failed_runs_are_listed_before_passed_ones_in_run_order() -> None:
    views = [RunView(record=_maze_record(name, t, 0.5), run_dir=None)
             for name, t in (("a", 1.0), ("b", None), ("c", 2.0), ("d", None))]
    html = render(views, "t")
    names = re.findall(r'<a href="#run-[^"]+">([a-d])</a>', html)
    assert names == ["b", "d", "a", "c"]


def test_collision_episodes_split_on_gaps() -> None:
    assert maze.collision_episodes([]) == 0
    assert maze.collision_episodes([1.00, 1.01, 1.02]) == 1
    assert maze.collision_episodes([1.00, 1.01, 3.0, 3.01, 7.0]) == 3


# --- chart helpers ------------------------------------------------------------------------

def test_colour_scale_ends_and_clamps() -> None:
    assert svg.colour(0.0) == "#440154"  # viridis' dark end: stopped
    assert svg.colour(1.0) == "#fde725"  # viridis' yellow end: v_max
    assert svg.colour(-3) == svg.colour(0.0) and svg.colour(7) == svg.colour(1.0)
    assert svg.colour(float("nan")) == svg.colour(0.0)


def test_nice_ticks_cover_the_range_with_round_steps() -> None:
    assert svg.nice_ticks(0.0, 100.0) == [0, 20, 40, 60, 80, 100]
    ticks = svg.nice_ticks(-0.53, 0.51, 5)
    assert ticks[0] >= -0.53 and ticks[-1] <= 0.51 and len(ticks) >= 4
    steps = {round(b - a, 9) for a, b in itertools.pairwise(ticks)}
    assert len(steps) == 1


def test_decimate_keeps_spikes_and_gaps() -> None:
    points: list[tuple[float, float | None]] = [(k * 0.01, 0.0) for k in range(10_000)]
    points[5_000] = (50.0, 9.0)
    points[7_000] = (70.0, None)
    out = svg.decimate(points, 500)
    assert len(out) <= 600
    assert (50.0, 9.0) in out
    assert any(v is None for _, v in out)


def _colour_one_at_a_time(u: float) -> str:
    # The scale as first written, one sample at a time: what svg.colours must give.
    u = 0.0 if not math.isfinite(u) else min(1.0, max(0.0, u))
    pos = u * 8
    i = min(int(pos), 7)
    a, b = svg._VIRIDIS[i], svg._VIRIDIS[i + 1]
    return "#" + "".join(f"{round(a[k] + (pos - i) * (b[k] - a[k])):02x}" for k in range(3))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.floats(min_value=-1.0, max_value=2.0) | st.floats(), max_size=300))
def test_colours_of_many_are_each_ones_colour(us: list[float]) -> None:
    # Every boundary between two rounded channel values too: k/2048 of the scale.
    us = us + [k / 2048 for k in range(2049)]
    assert svg.colours(us) == [_colour_one_at_a_time(u) for u in us]


_value = st.none() | st.sampled_from([0.0, -0.0, 1.0, math.inf, -math.inf]) | st.floats(
    min_value=-5, max_value=5)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.integers(0, 3), _value), min_size=1, max_size=4000),
       st.sampled_from([2, 3, 10, 500, 1500]))
def test_decimate_keeps_the_points_the_loop_keeps(steps: list, max_points: int) -> None:
    times = list(itertools.accumulate(0.01 * dt for dt, _ in steps))  # repeated times too
    points = [(t, v) for t, (_, v) in zip(times, steps, strict=True)]
    fast, loop = svg.decimate(points, max_points), svg.decimate_loop(points, max_points)
    assert len(fast) == len(loop)
    for a, b in zip(fast, loop, strict=True):
        assert a is b or (a[1] is None and a == b)  # the same samples, not just equal ones


def test_decimate_with_a_nan_keeps_what_min_and_max_keep() -> None:
    points = [(k * 0.01, math.nan if k % 7 == 0 else math.sin(k)) for k in range(5000)]
    fast, loop = svg.decimate(points, 500), svg.decimate_loop(points, 500)
    assert len(fast) == len(loop) and all(a is b for a, b in zip(fast, loop, strict=True))


def test_a_run_without_recording_or_scenario_still_reports_why(tmp_path: Path) -> None:
    record = _maze_record("lost", None, 0.5)
    record["scenario_path"] = str(tmp_path / "gone.toml")
    (tmp_path / "results.json").write_text(json.dumps({"version": 1, "runs": [record]}))
    html = write_report(tmp_path).read_text()
    assert "gone.toml not found: walls and obstacles not drawn" in html
    assert "no recording found for" in html
    assert 'class="trajectory"' not in html  # nothing to draw, and no empty plot either
