"""Building the `hilbench` parser (every start, `--help` too) imports only the standard
library and hilbench's own light modules: the command modules import what they run with
when they run. `hilbench perf startup` prints what the start costs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: Third-party packages a command runs with and no parser needs, each worth tens to
#: hundreds of milliseconds of every start. rich is among them: the commands print
#: with it, but argparse prints the help and the errors of the command line itself.
HEAVY = ("numpy", "can", "zenoh", "cryptography", "fmpy", "rich", "cantools", "pymavlink",
         "serial", "foxglove", "orjson", "mcap", "dask", "distributed", "google",
         "websockets", "scipy")

#: Run in a fresh interpreter: the modules that `CODE` imported, as JSON on the last line.
_PROBE = """
import json, sys
before = set(sys.modules)
{code}
new = sorted(set(sys.modules) - before)
print()
print(json.dumps(new))
"""

_BUILD_PARSER = "import hilbench.cli\nhilbench.cli.build_parser()"
#: `python -m hilbench ARGS` as a user starts it (help printed, exit 0).
_MAIN = """
import runpy
sys.argv = ["hilbench", *{argv!r}]
try:
    runpy.run_module("hilbench", run_name="__main__", alter_sys=True)
except SystemExit as exc:
    assert exc.code in (0, None), exc.code
"""


def _imported_by(code: str) -> list[str]:
    proc = subprocess.run([sys.executable, "-c", _PROBE.format(code=code)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.mark.parametrize("code", [
    _BUILD_PARSER,
    _MAIN.format(argv=["--help"]),
    _MAIN.format(argv=["run", "--help"]),
], ids=["build_parser", "hilbench --help", "hilbench run --help"])
def test_building_the_parser_imports_nothing_heavy(code: str) -> None:
    modules = _imported_by(code)
    assert "hilbench.cli" in modules and "hilbench.commands.run" in modules
    packages = {m.split(".")[0] for m in modules}
    heavy = sorted(packages & set(HEAVY))
    assert not heavy, f"the parser's imports pull in {', '.join(heavy)}"
    # Whatever else a command module might start importing at its top: only the standard
    # library and hilbench itself, or it says which package came in.
    outside = sorted(packages - set(sys.stdlib_module_names) - {"hilbench"})
    assert not outside, f"the parser's imports pull in {', '.join(outside)}"


def test_a_command_builds_only_its_own_parser() -> None:
    """`hilbench run ...` imports the run command's module, not the thirteen others
    (~25 ms of every start); `hilbench --help` lists them all."""
    run = _imported_by(_MAIN.format(argv=["run", "--help"]))
    others = sorted(m for m in run if m.startswith("hilbench.commands.")
                    and m not in ("hilbench.commands.run", "hilbench.commands.options"))
    assert "hilbench.commands.run" in run and not others, others
    every = _imported_by(_MAIN.format(argv=["--help"]))
    assert {f"hilbench.commands.{n}" for n in ("run", "campaign", "board")} <= set(every)


def test_a_run_imports_no_cryptography() -> None:
    """Only `hilbench certs` makes certificates: a run (with --tls too) needs the roles'
    names and files, not the library (80 ms of every run's start)."""
    modules = _imported_by("import hilbench.commands.run, hilbench.runner\n"
                           "import hilbench.security.options, hilbench.security.zenoh_tls")
    assert "hilbench.runner" in modules
    assert not [m for m in modules if m.split(".")[0] == "cryptography"]
