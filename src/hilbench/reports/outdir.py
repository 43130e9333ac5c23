"""What a `hilbench run --out` folder gets after its runs: recordings per run, then report.html."""

from __future__ import annotations

import sys
from pathlib import Path


def export_recordings(out_dir: Path, mcap: bool = True) -> list[Path]:
    """Write ultrasonic.tlog where the run did not tee one and, with `mcap`, bus.mcap, for
    every run; an MCAP newer than its bus.jsonl is already current and is left alone."""
    from hilbench.recording import export_mcap, export_tlog
    from hilbench.recording.bus_log import BUS_LOG
    from hilbench.recording.mcap_export import MCAP_NAME
    from hilbench.recording.tlog import TLOG_NAME

    written = []
    for run_dir in sorted((out_dir / "runs").glob("*/")):
        bus_log = run_dir / BUS_LOG
        if not bus_log.is_file():
            continue
        if mcap and not _newer(run_dir / MCAP_NAME, bus_log):
            written.append(export_mcap(run_dir))
        if not (run_dir / TLOG_NAME).is_file():
            written.append(export_tlog(run_dir))
    return written


def _newer(path: Path, than: Path) -> bool:
    try:
        return path.stat().st_mtime_ns >= than.stat().st_mtime_ns
    except OSError:
        return False


def finish_out_dir(out_dir: Path, mcap: bool = False) -> Path | None:
    """After `hilbench run`: the .tlog per run if not teed (and with `mcap` its bus.mcap),
    then report.html. MCAP is made on demand (`hilbench report DIR`, `run --mcap`): exporting
    it took ~2 s a maze trial, as long as simulating the trial in lockstep.

    A report that cannot be written must not turn a run's verdicts into a crash: the
    error is printed and None returned; the results and recordings are already on disk.
    """
    from hilbench.reports.html import write_report

    try:
        export_recordings(out_dir, mcap=mcap)
        return write_report(out_dir)
    except (OSError, ValueError) as exc:
        print(f"hilbench: report not written: {exc} (retry with `hilbench report "
              f"{out_dir}`)", file=sys.stderr)
        return None
