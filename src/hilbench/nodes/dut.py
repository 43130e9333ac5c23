"""DUT launcher: starts the unmodified controller binary from a template.

The launch contract is docs/contracts/dut-launch.md.

Standard input is closed; standard output and error go to the run's folder.
A DUT that exits during the run is a verdict (DUT_EXITED), not a bench error.
The DUT and everything it starts run as one unit (hilbench.containment): limited,
watched, and ended together at the end of the run; the run's record says what had to
be killed.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
from pathlib import Path
from typing import Any

from hilbench import bus as keys
from hilbench.containment import DEFAULT_LIMITS, GRACE_S, DutLimits, ProcessUnit
from hilbench.nodes import REFERENCE_DUT as REFERENCE_DUT  # defined there, for --help
from hilbench.nodes.base import Node, RunContext
from hilbench.oracles import Verdict

EXTERNAL = "external"


class DutCommandError(ValueError):
    """The DUT command template is unusable; exits 2 from the CLI."""


def render_command(template: str, can: str, ultrasonic: str, baud: int) -> list[str]:
    """Fill the `{can}`, `{ultrasonic}`, `{baud}` placeholders and split into argv."""
    try:
        argv = [a.format(can=can, ultrasonic=ultrasonic, baud=baud)
                for a in shlex.split(template)]
    except (KeyError, IndexError, ValueError) as exc:
        raise DutCommandError(
            f"--controller {template!r}: bad placeholder {exc} "
            "(use {can}, {ultrasonic} and {baud})"
        ) from None
    if not argv:
        raise DutCommandError("--controller: empty command")
    exe = argv[0]
    found = shutil.which(exe) if os.sep not in exe else (exe if os.access(exe, os.X_OK) else None)
    if found is None:
        hint = " (build it with `make` in the repository)" if "hilbench" in exe else ""
        raise DutCommandError(f"--controller: command not found or not executable: {exe}{hint}")
    return argv


def resolve_against(template: str, base_dir: Path) -> str:
    """`template` with a relative program path (`./ctl`, `build/ctl`) made absolute.

    A controller named in a user's file is relative to that file, wherever the bench runs
    from; a bare name (`my-ctl`) is still looked up on PATH, and placeholders stay as they are.
    """
    try:
        words = shlex.split(template)
    except ValueError:
        return template  # render_command reports the quoting error with the option's name
    if not words or os.sep not in words[0] or os.path.isabs(words[0]):
        return template
    words[0] = str((base_dir / words[0]).resolve())
    return shlex.join(words)


def describe_exit(returncode: int) -> str:
    """'exit status 3' or 'signal SIGSEGV' for a finished process."""
    if returncode < 0:
        try:
            return f"signal {signal.Signals(-returncode).name}"
        except ValueError:
            return f"signal {-returncode}"
    return f"exit status {returncode}"


class DutNode(Node):
    """Owns the DUT process: starts it before t = 0, watches it, stops it at the end."""

    name = "dut"
    period = 0.01
    #: The unit's use of its limits is sampled every this many steps (0.1 s of sim time).
    WATCH_EVERY = 10

    def __init__(self, template: str | None, limits: DutLimits = DEFAULT_LIMITS) -> None:
        self.template = template  # None: external DUT, the bench starts nothing
        self.limits = limits
        self.unit: ProcessUnit | None = None
        self.containment: dict[str, Any] = {}
        self._steps = 0
        self.argv: list[str] | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self.exited_at: float | None = None
        self.exit_description: str | None = None
        self.returncode: int | None = None
        self.cpu_s: float | None = None
        self.pid: int | None = None

    def start(self, ctx: RunContext) -> None:
        super().start(ctx)
        if self.template is None:
            return
        self.argv = render_command(self.template, ctx.can_channel, ctx.pty_path or "",
                                   ctx.baud)
        self.stdout = open(ctx.run_dir / "dut.stdout", "wb")  # noqa: SIM115 (closed in stop)
        self.stderr = open(ctx.run_dir / "dut.stderr", "wb")  # noqa: SIM115
        (ctx.run_dir / "dut.cmd").write_text(shlex.join(self.argv) + "\n")
        env = ctx.can.child_env(dict(os.environ)) if ctx.can is not None else dict(os.environ)
        # On lockstep the DUT's clocks and waits go on the run's virtual time.
        env = ctx.clock.dut_env(env, serial_path=ctx.pty_path)
        self.unit = ProcessUnit(self.limits)
        # Started in the run's CAN world (on the kernel: the run's network namespace).
        start = ctx.can.popen if ctx.can is not None else subprocess.Popen
        self.proc = start(
            self.argv, stdin=subprocess.DEVNULL, stdout=self.stdout, stderr=self.stderr,
            env=env, **self.unit.popen_kwargs(),
        )
        self.unit.started(self.proc)
        ctx.clock.adopt_dut(self.proc)

    def step(self, t: float) -> None:
        if self.proc is None:
            return
        self._steps += 1
        if self._steps % self.WATCH_EVERY == 0:
            self.unit.watch(t)  # type: ignore[union-attr]
        if self.exited_at is not None:
            return
        rc = self.proc.poll()
        if rc is not None:
            self.exited_at = t
            self.returncode = rc
            self.exit_description = describe_exit(rc)
            self.ctx.bus.put(keys.DUT_EVENT, {"t": round(t, 6), "event": "exited",
                                              "returncode": rc,
                                              "description": self.exit_description})

    def _cpu_seconds(self) -> float | None:
        # utime + stime of the DUT process, from /proc (Linux), in seconds.
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError, AttributeError):
            return None

    def figures(self) -> dict[str, Any]:
        return {"cpu_s": self.cpu_s, "pid": self.pid}

    def verdicts(self) -> list[Verdict]:
        """Failing verdicts of the unit: limits it reached, processes that had to be killed."""
        c = self.containment
        out = []
        if c.get("limit_hits"):
            out.append(Verdict("dut_limits", False, "DUT_LIMIT: " + "; ".join(
                f"{h['limit']}: {h['detail']}" for h in c["limit_hits"]), {
                    "hits": c["limit_hits"], "limits": c["limits"], "peaks": c["peaks"]}))
        # The main process's end is not judged (the launch contract); what it left behind
        # that ignored SIGTERM is.
        others = [k for k in c.get("killed", []) if not k["main"]]
        others_count = c.get("killed_count", 0) - (len(c.get("killed", [])) - len(others))
        if others_count or c.get("still_running"):
            names = ", ".join(f"pid {k['pid']} ({k['cmd']})" for k in others[:5])
            more = others_count - min(5, len(others))
            detail = (f"DUT_UNCONTAINED: {others_count} process(es) the DUT started ignored "
                      f"SIGTERM for {c.get('grace_s', 0):g} s and were killed: {names}"
                      f"{f' and {more} more' if more > 0 else ''}")
            if c.get("still_running"):
                detail += (f"; STILL RUNNING after SIGKILL: "
                           f"{', '.join(str(k['pid']) for k in c['still_running'])}")
            out.append(Verdict("dut_shutdown", False, detail,
                               {"killed_count": c["killed_count"], "killed": c["killed"],
                                "still_running": c["still_running"]}))
        return out

    def stop(self) -> None:
        proc = self.proc
        if proc is None:
            return
        self.cpu_s = self._cpu_seconds()
        self.pid = proc.pid
        self.proc = None
        unit = self.unit
        try:
            self.containment = {**unit.end(GRACE_S), "grace_s": GRACE_S}  # type: ignore[union-attr]
        finally:
            if proc.poll() is None:  # only if the unit could not end it
                proc.kill()
                proc.wait()
            self.stdout.close()
            self.stderr.close()
        Path(self.ctx.run_dir / "dut.exit").write_text(describe_exit(proc.returncode) + "\n")
