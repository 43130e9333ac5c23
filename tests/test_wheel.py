"""The wheel as a user gets it: built, installed in a clean venv outside the checkout, run.

Nothing here may see the checkout: the venv has no access to it (no PYTHONPATH, no
editable install), and every command runs from a folder of its own.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from support import REPO_ROOT

pytestmark = pytest.mark.slow


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def _run(cmd: list[str], cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=cwd, env=_clean_env(), capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A venv with only the wheel (and its dependencies) installed; returns its bin/."""
    root = tmp_path_factory.mktemp("wheel")
    built = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                  "-w", str(root / "dist"), str(REPO_ROOT)], cwd=root)
    assert built.returncode == 0, built.stderr[-3000:]
    wheels = list((root / "dist").glob("hilbench-*.whl"))
    assert len(wheels) == 1, wheels
    # Compiled programs inside: a platform wheel, never py3-none-any.
    assert "linux_x86_64" in wheels[0].name or "manylinux" in wheels[0].name, wheels[0].name
    venv = root / "venv"
    made = _run([sys.executable, "-m", "venv", str(venv)], cwd=root)
    assert made.returncode == 0, made.stderr
    pip = _run([str(venv / "bin" / "pip"), "install", "-q", str(wheels[0])], cwd=root)
    assert pip.returncode == 0, pip.stderr[-3000:]
    return venv / "bin"


def test_the_package_comes_from_the_venv(installed: Path, tmp_path: Path) -> None:
    where = _run([str(installed / "python"), "-c", "import hilbench; print(hilbench.__file__)"],
                 cwd=tmp_path)
    assert where.returncode == 0, where.stderr
    assert str(installed.parent) in where.stdout and str(REPO_ROOT) not in where.stdout


def test_builtin_safety_suite_from_the_wheel(installed: Path, tmp_path: Path) -> None:
    done = _run([str(installed / "hilbench"), "run", "safety", "--clock", "lockstep",
                 "--out", "out"], cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    runs = json.loads((tmp_path / "out" / "results.json").read_text())["runs"]
    assert sorted(r["scenario"] for r in runs) == ["ahead", "behind", "front_left",
                                                   "front_right", "rear_left", "rear_right"]
    assert all(r["passed"] for r in runs)
    assert (tmp_path / "out" / "report.html").is_file()


def test_a_users_project_with_its_own_controller_path(installed: Path, tmp_path: Path) -> None:
    """`hilbench init`, then the user's scenario and a campaign naming a controller by a
    path relative to the campaign file, all run from a folder that is neither."""
    init = _run([str(installed / "hilbench"), "init", "team"], cwd=tmp_path)
    assert init.returncode == 0, init.stderr
    project = tmp_path / "team"
    # "Their controller binary anywhere": a copy of the shipped reference, in their tree.
    shipped = _run([str(installed / "python"), "-c",
                    "from hilbench.resources import REFERENCE_CONTROLLER_PATH as p; print(p)"],
                   cwd=tmp_path).stdout.strip()
    (project / "build").mkdir()
    shutil.copy2(shipped, project / "build" / "team-controller")
    campaign = project / "campaigns" / "nightly.toml"
    text = campaign.read_text().replace(
        '# controller = "../build/my-controller',
        'controller = "../build/team-controller')
    assert 'controller = "../build/team-controller' in text
    campaign.write_text(text)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()

    run = _run([str(installed / "hilbench"), "run", str(project / "scenarios"), "--clock",
                "lockstep", "--out", "o"], cwd=elsewhere)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    camp = _run([str(installed / "hilbench"), "campaign", str(campaign), "--no-progress",
                 "--minimise", "0", "--out", "c"], cwd=elsewhere)
    assert camp.returncode == 0, camp.stdout[-2000:] + camp.stderr[-2000:]
    summary = json.loads((elsewhere / "c" / "summary.json").read_text())
    assert summary["counts"]["pass"] == summary["planned"] == 6
    cmd = next((elsewhere / "c" / "runs").glob("*/runs/*/dut.cmd")).read_text()
    assert str(project / "build" / "team-controller") in cmd
