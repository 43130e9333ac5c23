"""End to end: every fault kind against the reference controller.

Each built-in fault scenario runs with the real DUT, FMU, userspace CAN and pty
(in lockstep: virtual time, deterministic; tests/lockstep/test_lockstep_e2e.py checks that
lockstep and real time give the same verdicts), and once per world without its
faults. For every
fault the test checks that the fault really happened (the injector changed
something and the recording shows it), that the fault's verdict differs from
the same oracle on the run without it, and that the reference controller
gets the verdict the table in src/hilbench/faults/README.md records for it, passes
and failures alike (finding the failures is what the bench is for).
About a minute of runs (8 in real time: `hilbench faults table`).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hilbench.faults.table import FAULT_SCENARIOS, FaultRow, fault_table, markdown

pytestmark = pytest.mark.slow

#: The reference controller's verdict per fault scenario (src/hilbench/faults/README.md).
REFERENCE_PASSES = {
    "sonar_off_one": True, "sonar_off_all": True, "sonar_stuck": False, "sonar_noise": True,
    "sonar_ghost": False, "sonar_miss": False, "sonar_delay": True, "sonar_unplug": True,
    "sonar_bitflip": True, "sonar_truncate": True, "sonar_garbage": True, "sonar_baud": True,
    "can_drop": True, "can_delay": True, "can_duplicate": True, "can_reorder": True,
    "can_frozen_counter": True, "can_bad_crc": True, "can_silent_joystick": True,
    "can_silent_odometry": True, "can_error_frames": True, "can_bus_off": True,
    "can_babble": True, "driver_tremor": True, "driver_spasm": True, "driver_let_go": True,
    "driver_wrong_way": True, "world_popup_unavoidable": True, "world_popup": True,
    "world_crossing": False, "plant_slope": True, "plant_time_constants": True,
    "plant_weak_motor": False,
}
SCENARIOS = sorted(p.stem for p in FAULT_SCENARIOS.glob("*.toml"))


@pytest.fixture(scope="module")
def table(bench_built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, FaultRow]:
    out = tmp_path_factory.mktemp("faults")
    rows = fault_table([FAULT_SCENARIOS], out, clock="lockstep")
    (out / "table.md").write_text(markdown(rows) + "\n")
    print("\n" + markdown(rows))
    return {r.scenario: r for r in rows}


def test_every_kind_has_a_scenario() -> None:
    from hilbench.faults.spec import KINDS
    from hilbench.scenario import load_scenario

    covered = {f["kind"] for p in FAULT_SCENARIOS.glob("*.toml")
               for f in load_scenario(p).faults}
    assert covered == set(KINDS)
    assert set(SCENARIOS) == set(REFERENCE_PASSES)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_fault_is_applied_and_judged(table: dict[str, FaultRow], scenario: str) -> None:
    row = table[scenario]
    v, base = row.verdict, row.baseline
    assert v.data["exercised"], f"the fault did nothing: {v.detail}"
    assert not base.data["exercised"], f"baseline shows the fault: {base.detail}"
    assert row.differs
    assert v.passed == REFERENCE_PASSES[scenario], v.detail
