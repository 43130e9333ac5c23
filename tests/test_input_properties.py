"""Property-based tests (Hypothesis) of everything a user types or writes: the scenario
loader, the campaign loader, the fault-spec parser and the command line.

The property is the same everywhere: a valid input is accepted, anything else is refused
with exit 2 and a message naming the file and the field, or the option -- never a
traceback. Inputs are random and mutated valid files (wrong types, NaN and infinities,
huge and negative numbers, unicode and over-long names), random fault strings, and random
command lines with paths that cannot be written.

CI runs a bounded number of examples per test (HILBENCH_HYPOTHESIS_EXAMPLES, default 40);
`HILBENCH_HYPOTHESIS_EXAMPLES=2000 pytest tests/test_input_properties.py
--hypothesis-show-statistics` is the larger local run.
"""

from __future__ import annotations

import contextlib
import io
import os
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hilbench.campaign.design import plan
from hilbench.campaign.execute import make_task
from hilbench.campaign.spec import CampaignError, load_campaign
from hilbench.cli import main
from hilbench.faults.spec import FaultSpecError, parse_fault_arg, validate_specs
from hilbench.resources import CAMPAIGNS_DIR
from hilbench.scenario import BUILTIN_DIR, ScenarioError, load_scenario

EXAMPLES = int(os.environ.get("HILBENCH_HYPOTHESIS_EXAMPLES", "40"))
PROPERTY = settings(max_examples=EXAMPLES, deadline=None, derandomize=not EXAMPLES > 40,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])

SCENARIO_BASES = [BUILTIN_DIR / "safety" / "ahead.toml", BUILTIN_DIR / "maze" / "trial1.toml",
                  BUILTIN_DIR / "faults" / "can_babble.toml",
                  BUILTIN_DIR / "faults" / "world_popup.toml"]
CAMPAIGN_BASE = CAMPAIGNS_DIR / "smoke.toml"

# ---- values a careless or hostile user may write -------------------------------------------

nasty_text = st.one_of(
    st.text(max_size=40),
    st.text(alphabet=st.characters(codec="utf-8"), min_size=200, max_size=400),
    st.sampled_from(["", " ", "..", "../../etc/passwd", "a/b", "*", "$*", "a#b", "x" * 300,
                     "\u00e9\u00e8\u4e2d\u6587", "\U0001F600", "nan", "inf", "-1", "1e309",
                     "sonar_off", "all", "sensor99", "lockstep", "\x00", "\x1b[2J"]),
)
nasty_number = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, -0.0, 1e-320, 1e300, -1e300, 2**63, 2**64, 86401, 1e6 + 1]),
)
nasty_scalar = st.one_of(nasty_number, nasty_text, st.booleans())
nasty_value = st.recursive(
    nasty_scalar,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(nasty_text, inner, max_size=3)),
    max_leaves=6,
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path into a TOML document (tables and arrays)."""
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


def _set(doc: Any, path: tuple, value: Any, delete: bool) -> None:
    for k in path[:-1]:
        doc = doc[k]
    if delete:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


@st.composite
def mutated(draw, base: dict) -> dict:
    """`base` with one to three fields replaced, deleted or added."""
    doc = tomllib.loads(tomli_w.dumps(base))  # a deep copy
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if action == "add" or not paths:
            tables = [p for p in paths if isinstance(_get(doc, p), dict)]
            where = draw(st.sampled_from([(), *tables]))
            _get(doc, where)[draw(nasty_text)] = draw(nasty_value)
            continue
        path = draw(st.sampled_from(paths))
        _set(doc, path, draw(nasty_value), delete=action == "delete")
    return doc


def _get(doc: Any, path: tuple) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def _write_toml(path: Path, doc: dict) -> None:
    try:
        path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    except (TypeError, ValueError, UnicodeEncodeError):  # not representable in TOML
        path.write_bytes(repr(doc).encode("utf-8", "replace"))


@st.composite
def scenario_documents(draw) -> bytes:
    """Mutated valid scenarios, TOML with random bytes flipped, or random text."""
    base = tomllib.loads(draw(st.sampled_from(SCENARIO_BASES)).read_text())
    kind = draw(st.sampled_from(["mutated", "mutated", "mutated", "bytes", "text"]))
    if kind == "mutated":
        doc = draw(mutated(base))
        try:
            return tomli_w.dumps(doc).encode("utf-8")
        except (TypeError, ValueError, UnicodeEncodeError):
            return repr(doc).encode("utf-8", "replace")
    if kind == "bytes":
        raw = bytearray(tomli_w.dumps(base).encode())
        for _ in range(draw(st.integers(1, 8))):
            raw[draw(st.integers(0, len(raw) - 1))] = draw(st.integers(0, 255))
        return bytes(raw)
    return draw(st.text(max_size=200)).encode("utf-8", "surrogatepass")


# ---- the loaders ----------------------------------------------------------------------------

@PROPERTY
@given(data=scenario_documents())
def test_the_scenario_loader_never_raises_anything_but_a_named_error(tmp_path, data) -> None:
    path = tmp_path / "scenario.toml"
    path.write_bytes(data)
    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        assert str(exc).startswith(str(path)), exc
        return
    # Accepted: what `hilbench run` checks next must not raise either.
    from hilbench.runner import chair_limits
    from hilbench.world.geometry import World

    World(scenario.obstacles)
    chair_limits(scenario)
    with contextlib.suppress(FaultSpecError):
        validate_specs(list(scenario.faults), "faults")


def _campaign_base(tmp_path: Path) -> dict:
    base = tomllib.loads(CAMPAIGN_BASE.read_text())
    base["scenarios"] = ["basic/open_space.toml", "safety/ahead.toml"]  # built-in names
    return base


@PROPERTY
@given(data=st.data())
def test_the_campaign_loader_never_raises_anything_but_a_named_error(tmp_path, data) -> None:
    path = tmp_path / "campaign.toml"
    doc = data.draw(mutated(_campaign_base(tmp_path)))
    _write_toml(path, doc)
    try:
        campaign = load_campaign(path)
        runs = plan(campaign)
    except CampaignError as exc:
        assert str(exc).startswith(str(path)), exc
        return
    if runs:
        make_task(runs[0], campaign, tmp_path / "out")


VALID_FAULTS = ["sonar_off:sensor0@4+2", "sonar_noise:all@1,sigma=0.3", "can_drop:joystick@0.5+1",
                "can_babble:bus@1+2,id=5,rate=100", "world_popup:world@1,ahead=1.5",
                "plant_weak_motor:left@0,gain=0.5", "driver_spasm:driver@2+0.3,v=1,w=-1"]


@st.composite
def fault_texts(draw) -> str:
    text = draw(st.sampled_from(VALID_FAULTS))
    kind = draw(st.sampled_from(["splice", "splice", "random", "valid"]))
    if kind == "random":
        return draw(nasty_text)
    if kind == "splice":
        for _ in range(draw(st.integers(1, 3))):
            i = draw(st.integers(0, len(text)))
            j = draw(st.integers(i, len(text)))
            text = text[:i] + draw(st.one_of(nasty_text, nasty_number.map(str),
                                             st.sampled_from([",", "@", "+", ":", "=", ",="])))\
                + text[j:]
    return text


@PROPERTY
@given(text=fault_texts())
def test_the_fault_parser_never_raises_anything_but_a_named_error(text) -> None:
    try:
        validate_specs([parse_fault_arg(text)], "--fault")
    except FaultSpecError as exc:
        assert str(exc).startswith("--fault"), exc


@PROPERTY
@given(table=st.data())
def test_fault_tables_are_checked_field_by_field(table) -> None:
    base = {"kind": "sonar_ghost", "target": "sensor3", "start": 1.0, "duration": 2.0,
            "rate": 0.5, "min": 0.2, "max": 0.8}
    doc = table.draw(mutated(base))
    try:
        validate_specs([doc], "faults")
    except FaultSpecError as exc:
        assert str(exc).startswith("faults[0]"), exc


# ---- the command line -----------------------------------------------------------------------

class WouldRun(Exception):
    """Every check passed: the command would now start runs."""


def _run_main(argv: list[str]) -> tuple[int | str, str]:
    """main(argv) in this process: (exit status or 'ran', stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            status: int | str = main(argv)
        except SystemExit as exc:  # argparse
            status = exc.code if isinstance(exc.code, int) else 2
        except WouldRun:
            status = "ran"
    return status, err.getvalue()


def _check_refusal(status: int | str, stderr: str, argv: list[str]) -> None:
    assert status in ("ran", 0, 2), (status, stderr)
    assert "Traceback" not in stderr, stderr
    if status == 2:
        last = stderr.strip().splitlines()[-1]
        assert last.startswith(("hilbench: ", "hilbench run: error:", "hilbench campaign: error:",
                                "hilbench: error:")), stderr
        # The message names an option, or a file the user gave.
        named = [a for a in argv if a.startswith("--")] + [a for a in argv if "/" in a]
        assert any(n.split("=")[0] in last for n in named) or "error:" in last or (
            "scenario" in last), (last, argv)


def _bad_paths(tmp: Path) -> st.SearchStrategy[str]:
    return st.sampled_from([str(tmp / "out"), "/proc/x", "/dev/null", "/dev/null/x",
                            str(tmp / ("a" * 300)), str(tmp / "file.txt"), "/", ""])


def _run_option_values(tmp: Path) -> dict[str, st.SearchStrategy[str]]:
    cli_text = st.text(alphabet=st.characters(blacklist_characters="\x00",
                                              blacklist_categories=["Cs"]), max_size=40)
    number = st.one_of(st.integers(-(2**70), 2**70).map(str), cli_text,
                       st.sampled_from(["nan", "inf", "-0", "1e3"]))
    return {
        "--seed": number, "--baud": number, "--repeat-degraded": number,
        "--out": _bad_paths(tmp), "--junit": _bad_paths(tmp).map(lambda p: p + "/j.xml"),
        "--can": cli_text, "--run-id": cli_text, "--ultrasonic": cli_text,
        "--clock": st.one_of(st.sampled_from(["realtime", "lockstep"]), cli_text),
        "--can-backend": st.one_of(st.sampled_from(["auto", "userspace"]), cli_text),
        "--fault": st.one_of(fault_texts().filter(lambda s: "\x00" not in s), cli_text),
        "--dut-limit": st.one_of(
            st.tuples(st.sampled_from(["memory_mb", "processes", "cpu_s", "bogus"]),
                      number).map("=".join), cli_text),
        "--controller": st.one_of(st.sampled_from(["external", "/nonexistent {can}", "{bad}",
                                                   "sh -c 'exit 0' {can}", "", "'"]), cli_text),
        "--zenoh-listen": st.one_of(st.sampled_from(["tcp/127.0.0.1:0", "garbage",
                                                     "tcp/999.1.1.1:99999", "foo/bar"]),
                                    cli_text),
        "--remote-node": cli_text,
    }


@pytest.fixture()
def no_runs(monkeypatch):
    """Stop `hilbench run` and `hilbench campaign` where they would start the first run."""
    import hilbench.campaign.engine as engine
    import hilbench.run_pool as run_pool
    import hilbench.runner as runner

    def would_run(*_a, **_k):
        raise WouldRun

    monkeypatch.setattr(runner, "run_scenario", would_run)
    monkeypatch.setattr(engine, "run_campaign", would_run)
    # Lockstep runs would otherwise go to worker processes, which may not see the patch.
    monkeypatch.setattr(run_pool, "idle_cores", lambda **_: 1)


@PROPERTY
@given(data=st.data())
def test_the_run_command_line_never_gives_a_traceback(tmp_path, no_runs, data) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text('duration = 1\n[driver]\nmodel = "blind"\n')
    (tmp_path / "file.txt").write_text("x")
    paths = data.draw(st.lists(st.sampled_from(
        [str(scenario), "safety", str(tmp_path / "nothing.toml"), str(tmp_path), "maze/trial1.toml",
         str(tmp_path / "file.txt")]), min_size=1, max_size=3))
    values = _run_option_values(tmp_path)
    chosen = data.draw(st.lists(st.sampled_from(sorted(values)), max_size=5))
    argv = ["run", *paths]
    if "--out" not in chosen:
        argv += ["--out", str(tmp_path / "out")]
    for option in chosen:
        argv += [option, data.draw(values[option])]
    status, stderr = _run_main(argv)
    _check_refusal(status, stderr, argv)


@PROPERTY
@given(data=st.data())
def test_the_campaign_command_line_never_gives_a_traceback(tmp_path, no_runs, data) -> None:
    path = tmp_path / "campaign.toml"
    if data.draw(st.booleans()):
        _write_toml(path, data.draw(mutated(_campaign_base(tmp_path))))
    else:
        _write_toml(path, _campaign_base(tmp_path))
    number = st.one_of(st.integers(-(2**40), 2**40).map(str), st.text(max_size=10).filter(
        lambda s: "\x00" not in s and not s.startswith("-")))
    argv = ["campaign", data.draw(st.sampled_from([str(path), str(tmp_path / "none.toml"),
                                                   str(tmp_path)]))]
    argv += ["--out", data.draw(_bad_paths(tmp_path))]
    for option in data.draw(st.lists(st.sampled_from(["--workers", "--minimise",
                                                      "--minimise-budget"]), max_size=3)):
        argv += [option, data.draw(number)]
    argv += data.draw(st.lists(st.sampled_from(["--plan", "--resume", "--summary-only",
                                                "--no-progress"]), max_size=2, unique=True))
    status, stderr = _run_main(argv)
    _check_refusal(status, stderr, argv)
