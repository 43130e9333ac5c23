"""What a `hilbench run --out` folder gets after its runs: recordings per run, then report.html."""

from __future__ import annotations

import sys
from pathlib import Path


def export_recordings(out_dir: Path) -> list[Path]:
    """Write bus.mcap, and ultrasonic.tlog where the run did not tee one, for every run."""
    from hilbench.recording import export_mcap, export_tlog
    from hilbench.recording.tlog import TLOG_NAME

    written = []
    for run_dir in sorted((out_dir / "runs").glob("*/")):
        if not (run_dir / "bus.jsonl").is_file():
            continue
        written.append(export_mcap(run_dir))
        if not (run_dir / TLOG_NAME).is_file():
            written.append(export_tlog(run_dir))
    return written


def finish_out_dir(out_dir: Path) -> Path | None:
    """After `hilbench run`: MCAP (and .tlog if not teed) per run, then report.html.

    A report that cannot be written must not turn a run's verdicts into a crash: the
    error is printed and None returned; the results and recordings are already on disk.
    """
    from hilbench.reports.html import write_report

    try:
        export_recordings(out_dir)
        return write_report(out_dir)
    except (OSError, ValueError) as exc:
        print(f"hilbench: report not written: {exc} (retry with `hilbench report "
              f"{out_dir}`)", file=sys.stderr)
        return None
