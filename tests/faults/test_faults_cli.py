"""A fault spec with a bad kind, target or parameter exits 2 and names it."""

from __future__ import annotations

from pathlib import Path

import pytest
from support import REPO_ROOT, hilbench

AHEAD = REPO_ROOT / "src" / "hilbench" / "scenarios" / "safety" / "ahead.toml"



@pytest.mark.parametrize("fault, named", [
    ("bogus:all@1", "kind"),
    ("sonar_off:sensor40@1", "target"),
    ("can_drop:joystick@1,rate=3", "rate"),
    ("can_drop:joystick@1,ratio=0.5", "ratio"),
    ("can_drop:joystick@soon", "--fault"),
])
def test_bad_cli_fault_exits_2_naming_it(fault: str, named: str, tmp_path: Path) -> None:
    proc = hilbench("run", str(AHEAD), "--fault", fault, "--out", str(tmp_path))
    assert proc.returncode == 2, proc.stderr
    assert named in proc.stderr
    assert not (tmp_path / "runs").exists()  # refused before anything ran


def test_bad_scenario_fault_exits_2_naming_file_and_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = 5\n[driver]\nmodel = "keypress"\n'
                   'timeline = [{ t = 0.0, keys = "" }]\n'
                   '[[faults]]\nkind = "sonar_off"\ntarget = "all"\n'
                   '[[faults]]\nkind = "sonar_noise"\ntarget = "all"\nsigma = -1\n')
    proc = hilbench("run", str(bad), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2, proc.stderr
    assert "bad.toml" in proc.stderr and "faults[1].sigma" in proc.stderr
