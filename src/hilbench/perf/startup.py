"""`hilbench perf startup`: what starting `hilbench` costs before a command does anything.

Every `hilbench` command pays it (a lockstep suite of a few seconds, each run of a
campaign's `exec` launcher). Prints the wall time, best of RUNS and the median, of:

* the bare interpreter (`python -c pass`): the floor no change to hilbench can go under;
* `hilbench --help` and `hilbench run --help`, this package as it is installed;
* `hilbench --help` from source: a copy of the package without bytecode, run with
  PYTHONDONTWRITEBYTECODE=1, which is every start where that is set and nothing compiled
  the package (`scripts/setup.sh` does, with `python -m compileall src`);

measured in alternating rounds, so that load from others falls on each alike. Then how
many of the package's modules have bytecode up to date, and what building the parser
imports (modules, and the slowest top-level imports from `python -X importtime`).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import hilbench

#: Starts per command measured (the best and the median are printed).
RUNS = 5
#: The package's folder and the folder to put first on PYTHONPATH to import this copy.
PACKAGE_DIR = Path(hilbench.__file__).resolve().parent
_BUILD_PARSER = "import hilbench.cli; hilbench.cli.build_parser()"


def package_env(parent: Path, *, write_bytecode: bool | None = None) -> dict[str, str]:
    """The environment of a child that imports the `hilbench` in `parent` (first on the
    path); `write_bytecode=False` sets PYTHONDONTWRITEBYTECODE, None leaves it as it is."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(parent), env.get("PYTHONPATH")) if p)
    if write_bytecode is False:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def start_s(argv: list[str], env: dict[str, str] | None = None) -> float:
    """Wall seconds of one `python ARGV` to its exit (output discarded)."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, *argv], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, env=env)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"python {' '.join(argv)}: exit {done.returncode}: "
                           f"{done.stderr[-500:]}")
    return wall


def help_s(runs: int = RUNS) -> list[float]:
    """Wall seconds of `runs` starts of `hilbench --help`, this package as installed."""
    env = package_env(PACKAGE_DIR.parent)
    return [start_s(["-m", "hilbench", "--help"], env) for _ in range(runs)]


def compiled_modules(package_dir: Path = PACKAGE_DIR) -> tuple[int, int]:
    """(modules whose bytecode is there and not older than their source, modules)."""
    sources = [p for p in package_dir.rglob("*.py") if "__pycache__" not in p.parts]
    fresh = 0
    for source in sources:
        cached = Path(importlib.util.cache_from_source(str(source)))
        if cached.exists() and cached.stat().st_mtime >= source.stat().st_mtime:
            fresh += 1
    return fresh, len(sources)


def parser_imports(env: dict[str, str]) -> tuple[int, float, list[tuple[str, float]]]:
    """What building the parser imports: (modules, seconds, the five slowest top-level
    imports with their seconds), from `python -X importtime` after the interpreter's own
    start-up (`site` and what it imports)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", _BUILD_PARSER],
                          capture_output=True, text=True, env=env, check=True)
    rows = []
    for line in done.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = line[len("import time:"):].split("|", 2)
        if cumulative.strip().isdigit():
            rows.append((name, int(cumulative) / 1e6))
    # The interpreter's start-up ends with `site` at the top level; the parser's imports
    # follow it.
    after_site = next((i + 1 for i, (name, _) in enumerate(rows) if name == " site"), 0)
    mine = rows[after_site:]
    top = [(name.strip(), s) for name, s in mine if not name.startswith("  ")]
    slowest = sorted(top, key=lambda row: -row[1])[:5]
    return len(mine), sum(s for _, s in top), slowest


def _row(label: str, walls: list[float], floor: float | None = None) -> str:
    best = min(walls)
    over = f"  (interpreter + {best - floor:.3f} s)" if floor is not None else ""
    return (f"{label:<44} best {best:6.3f} s  median {statistics.median(walls):6.3f} s"
            f"{over}")


def main(args: argparse.Namespace) -> int:
    """Print the figures; exit 0."""
    installed = package_env(PACKAGE_DIR.parent)
    with tempfile.TemporaryDirectory(prefix="perf-startup-") as tmp:
        # The Python files only: nothing built is needed to print the help.
        shutil.copytree(PACKAGE_DIR, Path(tmp) / "hilbench",
                        ignore=shutil.ignore_patterns("__pycache__", "data", "build", "*.so"))
        from_source = package_env(Path(tmp), write_bytecode=False)
        starts = {
            "python -c pass (the interpreter alone)": (["-c", "pass"], installed),
            "hilbench --help": (["-m", "hilbench", "--help"], installed),
            "hilbench run --help": (["-m", "hilbench", "run", "--help"], installed),
            "hilbench --help from source (no bytecode)": (["-m", "hilbench", "--help"],
                                                          from_source),
        }
        walls: dict[str, list[float]] = {label: [] for label in starts}
        for _ in range(RUNS):
            for label, (argv, env) in starts.items():
                walls[label].append(start_s(argv, env))
    labels = list(starts)
    floor = min(walls[labels[0]])
    print(f"start-up, {RUNS} starts each in alternating rounds ({sys.executable}):")
    print(_row(labels[0], walls[labels[0]]))
    for label in labels[1:]:
        print(_row(label, walls[label], floor))
    installed_s, source_s = min(walls["hilbench --help"]), min(walls[labels[-1]])
    print(f"bytecode saves {source_s - installed_s:.3f} s a start "
          f"({source_s / installed_s:.2f}x)")
    fresh, total = compiled_modules()
    hint = "" if fresh == total else " (`python -m compileall src` or scripts/setup.sh)"
    print(f"bytecode up to date for {fresh} of the package's {total} modules in "
          f"{PACKAGE_DIR}{hint}")
    count, seconds, slowest = parser_imports(installed)
    print(f"building the parser imports {count} modules in {seconds:.3f} s; slowest: "
          + ", ".join(f"{name} {1000 * s:.0f} ms" for name, s in slowest))
    return 0
