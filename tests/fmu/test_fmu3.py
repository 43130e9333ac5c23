"""The FMI 3.0 build of the chair model: valid, and the same trajectories as the FMI 2.0 build."""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from support import REPO_ROOT

FMU2 = REPO_ROOT / "fmu" / "build" / "wheelchair.fmu"
FMU3 = REPO_ROOT / "fmu" / "build" / "wheelchair-fmi3.fmu"
OUTPUTS = ["x", "y", "heading", "v", "w", "omega_left", "omega_right"]


@pytest.fixture(scope="session")
def chair_fmus() -> tuple[Path, Path]:
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "fmu")], check=True)
    return FMU2, FMU3


def test_fmi3_build_is_valid(chair_fmus: tuple[Path, Path]) -> None:
    _, fmu3 = chair_fmus
    assert validate_fmu(str(fmu3)) == []
    md = read_model_description(str(fmu3))
    assert md.fmiVersion == "3.0"
    assert md.coSimulation is not None and md.modelExchange is None
    md2 = read_model_description(str(chair_fmus[0]))

    # Same variables, value references, kinds and start values as the FMI 2 build.
    def table(m):
        return {v.name: (v.valueReference, v.causality, v.variability, v.start)
                for v in m.modelVariables}

    assert table(md) == table(md2)
    assert md.guid == md2.guid


def _input_table() -> list[tuple[float, float, float, float]]:
    # (time, v_cmd, w_cmd, slope): drive, reverse request, release, slope.
    return [(0.0, 0.45, 0.3, 0.0), (2.0, -0.3, 0.0, 0.0), (4.5, 0.0, 0.0, 0.0),
            (6.0, 0.2, -0.5, 0.05), (8.0, 0.0, 0.0, 0.05)]


def test_fmi3_and_fmi2_builds_give_the_same_trajectory(chair_fmus: tuple[Path, Path]) -> None:
    import numpy as np

    rows = _input_table()
    signals = np.array(rows, dtype=[("time", float), ("v_cmd", float), ("w_cmd", float),
                                    ("slope", float)])
    results = [
        simulate_fmu(str(path), stop_time=10.0, output_interval=0.01, input=signals,
                     output=OUTPUTS)
        for path in chair_fmus
    ]
    for name in OUTPUTS:
        assert np.array_equal(results[0][name], results[1][name]), name
    assert results[0]["v"][-1] == 0.0  # released on a gentle slope: the brake holds


def test_fmi3_bad_input_is_refused_and_the_instance_keeps_working(
    chair_fmus: tuple[Path, Path],
) -> None:
    _, fmu3 = chair_fmus
    md = read_model_description(str(fmu3))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fmu3))
    messages: list[str] = []

    def log(_env, _status, _category, message) -> None:
        messages.append(message.decode())

    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmi3")
    try:
        fmu.instantiate(logMessage=log)
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        fmu.setFloat64([vr["v_cmd"]], [0.3])
        t = 0.0
        for _ in range(50):
            fmu.doStep(t, 0.01)
            t += 0.01
        before = fmu.getFloat64([vr[n] for n in OUTPUTS])
        for call, args, needle in [
            (fmu.setFloat64, ([vr["v_cmd"]], [math.nan]), "v_cmd"),
            (fmu.setFloat64, ([vr["slope"]], [math.inf]), "slope"),
            (fmu.setFloat64, ([4242], [1.0]), "4242"),
            (fmu.getFloat64, ([4242],), "4242"),
            (fmu.setInt32, ([vr["v_cmd"]], [1]), "unknown value reference"),
            (fmu.doStep, (t, 0.0), "communicationStepSize"),
            (fmu.doStep, (t, -1.0), "communicationStepSize"),
        ]:
            count = len(messages)
            with pytest.raises(FMICallException):
                call(*args)
            assert any(needle in m for m in messages[count:]), (needle, messages[count:])
        assert fmu.getFloat64([vr[n] for n in OUTPUTS]) == before
        fmu.doStep(t, 0.01)
        assert fmu.getFloat64([vr["v"]])[0] > before[OUTPUTS.index("v")]
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
