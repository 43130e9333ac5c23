"""What a `hilbench run --out` folder gets after its runs: recordings per run, then report.html."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any


def export_recordings(out_dir: Path, mcap: bool = True) -> list[Path]:
    """Write ultrasonic.tlog where the run did not tee one and, with `mcap`, bus.mcap, for
    every run; an MCAP newer than its bus.jsonl is already current and is left alone."""
    written = []
    for run_dir in sorted((out_dir / "runs").glob("*/")):
        written += export_run(run_dir, mcap)
    return written


def export_run(run_dir: Path, mcap: bool = True) -> list[Path]:
    """One run folder's part of `export_recordings` (nothing without a bus.jsonl)."""
    from hilbench.recording import export_mcap, export_tlog
    from hilbench.recording.bus_log import BUS_LOG
    from hilbench.recording.mcap_export import MCAP_NAME
    from hilbench.recording.tlog import TLOG_NAME

    bus_log = run_dir / BUS_LOG
    if not bus_log.is_file():
        return []
    written = []
    if mcap and not _newer(run_dir / MCAP_NAME, bus_log):
        written.append(export_mcap(run_dir))
    if not (run_dir / TLOG_NAME).is_file():
        written.append(export_tlog(run_dir))
    return written


def finish_run(record: dict[str, Any], out_dir: Path, mcap: bool = False
               ) -> tuple[str, Any]:
    """One finished run's share of `finish_out_dir`, done where the run ran while other
    runs still go: its recordings exported, then its report section drawn
    (`write_report`'s `built`: (record key, section))."""
    from hilbench.reports.html import build_run_section

    out_dir = Path(out_dir)
    export_run(out_dir / "runs" / Path(record.get("run_dir", "")).name, mcap)
    return build_run_section(record, out_dir)


def _newer(path: Path, than: Path) -> bool:
    try:
        return path.stat().st_mtime_ns >= than.stat().st_mtime_ns
    except OSError:
        return False


def finish_out_dir(out_dir: Path, mcap: bool = False,
                   built: Mapping[str, Any] | None = None) -> Path | None:
    """After `hilbench run`: the .tlog per run if not teed (and with `mcap` its bus.mcap),
    then report.html. MCAP is made on demand (`hilbench report DIR`, `run --mcap`): exporting
    it took ~2 s a maze trial, as long as simulating the trial in lockstep.

    A report that cannot be written must not turn a run's verdicts into a crash: the
    error is printed and None returned; the results and recordings are already on disk.
    `built`: run sections already drawn (`write_report`'s).
    """
    from hilbench.reports.html import write_report

    try:
        export_recordings(out_dir, mcap=mcap)
        return write_report(out_dir, built=built)
    except (OSError, ValueError) as exc:
        print(f"hilbench: report not written: {exc} (retry with `hilbench report "
              f"{out_dir}`)", file=sys.stderr)
        return None
