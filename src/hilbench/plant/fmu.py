"""The chair-dynamics FMU (fmu/build/wheelchair.fmu) as a small Python object.

A thin layer over fmpy: the FMU is read and extracted once per process (per
build of the file), each ChairModel is one FMI 2.0 Co-Simulation instance.
Errors the FMU reports (a NaN input, an out-of-range parameter, a bad step)
come back as ValueError carrying the FMU's own message, which names the
variable and its valid range; the instance stays usable afterwards.

Internal step: the FMU splits every communication step h into
ceil(h / h_internal) equal substeps (parameter ``h_internal``, default 1 ms),
so the bench's 10 ms step runs ten 1 ms substeps. The velocities are exact at
any step size; only the position depends (to second order) on the substep.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import tempfile
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Component,
    fmi2Real,
    fmi2True,
    fmi2ValueReference,
    fmi2Warning,
)

from hilbench.lifecycle import ShutsDownOnExit
from hilbench.resources import BUILD_HINT, FMU_PATH

OUTPUT_NAMES: tuple[str, ...] = (
    "x",
    "y",
    "heading",
    "v",
    "w",
    "omega_left",
    "omega_right",
)
INPUT_NAMES: tuple[str, ...] = ("v_cmd", "w_cmd", "slope")

def default_fmu_path() -> Path:
    """The chair FMU shipped with the package (`make` copies it there from `fmu/build/`)."""
    return FMU_PATH


@dataclass(frozen=True)
class ChairState:
    """The chair at time t: pose (m, m, rad), velocities (m/s, rad/s), wheel speeds (rad/s)."""

    t: float
    x: float
    y: float
    heading: float
    v: float
    w: float
    omega_left: float
    omega_right: float


@dataclass(frozen=True)
class _Unpacked:
    model_description: Any
    directory: Path


# One extraction per FMU file version, shared by all instances in the process;
# the temporary directories are removed when the interpreter exits.
_unpacked: dict[tuple[str, int, int], _Unpacked] = {}
_temp_dirs: list[tempfile.TemporaryDirectory[str]] = []
_unpack_lock = threading.Lock()


def _unpack(fmu_path: Path) -> _Unpacked:
    if not fmu_path.is_file():
        raise FileNotFoundError(f"chair FMU not found at {fmu_path}: {BUILD_HINT}")
    stat = fmu_path.stat()
    key = (str(fmu_path.resolve()), stat.st_mtime_ns, stat.st_size)
    with _unpack_lock:
        found = _unpacked.get(key)
        if found is None:
            temp = tempfile.TemporaryDirectory(prefix="wheelchair-fmu-")
            _temp_dirs.append(temp)
            directory = Path(extract(str(fmu_path), unzipdir=temp.name))
            found = _Unpacked(read_model_description(str(directory)), directory)
            _unpacked[key] = found
        return found


class ChairModel(ShutsDownOnExit):
    """One instance of the chair FMU, initialised and ready to step from t = 0.

    Use as a context manager or call terminate(); both are idempotent.
    """

    def __init__(
        self,
        fmu_path: Path | None = None,
        parameters: dict[str, float] | None = None,
        instance_name: str = "chair",
    ) -> None:
        unpacked = _unpack(Path(fmu_path) if fmu_path is not None else default_fmu_path())
        md = unpacked.model_description
        self.instance_name = instance_name
        self._variables = {v.name: v for v in md.modelVariables}
        self.parameter_names: list[str] = [
            v.name for v in md.modelVariables if v.causality == "parameter"
        ]
        self.defaults: dict[str, float] = {
            v.name: _start_as_float(v) for v in md.modelVariables if v.causality == "parameter"
        }
        self._initial_parameters = dict(parameters or {})
        for name in self._initial_parameters:
            self._check_parameter_name(name)

        # Preallocated ctypes arrays: the bench reads the state every 10 ms.
        state_names = ("time", *OUTPUT_NAMES)
        self._state_vrs = (fmi2ValueReference * len(state_names))(
            *(self._variables[n].valueReference for n in state_names)
        )
        self._state_values = (fmi2Real * len(state_names))()
        self._input_vrs = [self._variables[n].valueReference for n in INPUT_NAMES]
        # Made once: fmpy's setReal builds both ctypes arrays on every call.
        self._input_vr_array = (fmi2ValueReference * len(INPUT_NAMES))(*self._input_vrs)
        self._input_values = (fmi2Real * len(INPUT_NAMES))()
        self._log: deque[str] = deque(maxlen=1000)
        self._callbacks = self._make_callbacks()
        self._fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=str(unpacked.directory),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._alive = False
        self._initialized = False
        try:
            self._fmu.instantiate(callbacks=self._callbacks)
        except Exception as exc:
            self._fmu.freeLibrary()
            message = f"{instance_name}: fmi2Instantiate failed: {self._last_log()}"
            raise RuntimeError(message) from exc
        self._alive = True
        # The three calls of every step, bound once straight to the library: fmpy's wrappers
        # look the function up, check for a call logger and re-convert every argument (~2 us
        # a call, as much as the FMU's ten substeps). Without argtypes every argument must be
        # a ctypes object of the C type (made here, the doubles updated in place): a wrong
        # one would not be caught. Status codes are checked by the callers.
        dll = self._fmu.dll
        self._component = fmi2Component(self._fmu.component)
        self._c_set_real = _c_function(dll, "fmi2SetReal")
        self._c_get_real = _c_function(dll, "fmi2GetReal")
        self._c_do_step = _c_function(dll, "fmi2DoStep")
        self._n_inputs = ctypes.c_size_t(len(INPUT_NAMES))
        self._n_state = ctypes.c_size_t(len(state_names))
        self._step_from = fmi2Real()
        self._step_size = fmi2Real()
        self._no_set_state = fmi2Boolean(fmi2True)
        try:
            self._start(self._initial_parameters)
        except Exception:
            self.terminate()
            raise

    # ---------------------------------------------------------------- public

    @classmethod
    def default_parameters(cls, fmu_path: Path | None = None) -> dict[str, float]:
        """The FMU's parameter start values, without instantiating it."""
        md = _unpack(Path(fmu_path) if fmu_path is not None else default_fmu_path())
        return {
            v.name: _start_as_float(v)
            for v in md.model_description.modelVariables
            if v.causality == "parameter"
        }

    def set_inputs(self, v_cmd: float, w_cmd: float, slope: float = 0.0) -> None:
        """Set the commanded v (m/s), w (rad/s) and the slope (rad, nose up) for the next steps."""
        self._require_alive()
        values = self._input_values
        values[0], values[1], values[2] = v_cmd, w_cmd, slope
        status = self._c_set_real(self._component, self._input_vr_array, self._n_inputs, values)
        if status > fmi2Warning:
            raise ValueError(f"{self.instance_name}: set_inputs refused: {self._last_log()}")

    def set_parameter(self, name: str, value: float) -> None:
        """Change a parameter; tunable ones may change mid-run (x0, y0, heading0 only at reset)."""
        self._require_alive()
        variable = self._check_parameter_name(name)
        if self._initialized and variable.variability == "fixed":
            raise ValueError(
                f"{self.instance_name}: parameter {name!r} is fixed once the run has started; "
                f"pass it to ChairModel(parameters=...) or reset(parameters=...)"
            )
        self._set_parameter(variable, value)

    def get_parameter(self, name: str) -> float:
        """The parameter's current value in the FMU (Booleans as 0.0 / 1.0)."""
        self._require_alive()
        variable = self._check_parameter_name(name)
        if variable.type == "Boolean":
            return 1.0 if self._fmu.getBoolean([variable.valueReference])[0] else 0.0
        return float(self._fmu.getReal([variable.valueReference])[0])

    def do_step(self, h: float) -> ChairState:
        """Advance by h seconds from the current time and return the new state."""
        return ChairState(*self.advance(h))

    def advance(self, h: float) -> list[float]:
        """Advance by h seconds; the new state as [t, *OUTPUT_NAMES] (do_step without the
        ChairState, for a caller that steps every 10 ms)."""
        self._require_alive()
        try:
            self._step_size.value = h
        except TypeError as exc:
            raise ValueError(f"{self.instance_name}: do_step: expected numbers, got "
                             f"{(self._time, h)!r}") from exc
        self._step_from.value = self._time
        status = self._c_do_step(self._component, self._step_from, self._step_size,
                                 self._no_set_state)
        if status > fmi2Warning:
            raise ValueError(f"{self.instance_name}: do_step refused: {self._last_log()}")
        return self._read()

    def state(self) -> ChairState:
        """The current state (time and outputs)."""
        self._require_alive()
        return ChairState(*self._read())

    def _read(self) -> list[float]:
        values = self._state_values
        if self._c_get_real(self._component, self._state_vrs, self._n_state, values) > fmi2Warning:
            raise ValueError(f"{self.instance_name}: reading the state refused: "
                             f"{self._last_log()}")
        out = values[:]
        self._time = out[0]
        return out

    @property
    def time(self) -> float:
        """The instance's simulation time, s."""
        return self._time

    @property
    def brake_engaged(self) -> bool:
        """Whether the holding brake is engaged."""
        self._require_alive()
        return bool(self._fmu.getBoolean([self._variables["brake_engaged"].valueReference])[0])

    @property
    def reversal_braking(self) -> bool:
        """Whether a reversal request is currently being treated as a released joystick."""
        self._require_alive()
        vr = self._variables["reversal_braking"].valueReference
        return bool(self._fmu.getBoolean([vr])[0])

    @property
    def slave(self) -> FMU2Slave:
        """The underlying fmpy FMU2Slave, for low-level FMI calls and benchmarks."""
        return self._fmu

    @property
    def log(self) -> list[str]:
        """Messages the FMU logged for this instance, oldest first."""
        return list(self._log)

    def reset(self, parameters: dict[str, float] | None = None) -> ChairState:
        """Back to t = 0 at rest with the constructor's parameters updated by `parameters`."""
        self._require_alive()
        merged = {**self._initial_parameters, **(parameters or {})}
        for name in merged:
            self._check_parameter_name(name)
        self._call("reset", self._fmu.reset)
        self._initialized = False
        self._start(merged)
        return self.state()

    def terminate(self) -> None:
        """End the run and free the instance; safe to call more than once."""
        if not self._alive:
            return
        self._alive = False
        try:
            if self._initialized:
                self._fmu.terminate()
        finally:
            self._fmu.freeInstance()

    def shutdown(self) -> None:
        """The end of a `with` block: terminate()."""
        self.terminate()

    def __del__(self) -> None:
        # At interpreter shutdown the library may already be gone.
        with contextlib.suppress(Exception):
            self.terminate()

    # --------------------------------------------------------------- private

    def _start(self, parameters: dict[str, float]) -> None:
        self._call("setup", self._fmu.setupExperiment, None, 0.0)
        for name, value in parameters.items():
            self._set_parameter(self._variables[name], value)
        self._call("initialise", self._fmu.enterInitializationMode)
        self._call("initialise", self._fmu.exitInitializationMode)
        self._initialized = True
        self._time = 0.0
        self.state()

    def _set_parameter(self, variable: Any, value: float) -> None:
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ValueError(
                f"{self.instance_name}: parameter {variable.name!r} must be a number, "
                f"got {value!r}"
            ) from None
        if variable.type == "Boolean":
            if number not in (0.0, 1.0):
                raise ValueError(
                    f"{self.instance_name}: parameter {variable.name!r} is a Boolean: "
                    f"pass 0/1 or False/True, got {value!r}"
                )
            self._call(f"parameter {variable.name}", self._fmu.setBoolean,
                       [variable.valueReference], [number != 0.0])
        else:
            self._call(f"parameter {variable.name}", self._fmu.setReal,
                       [variable.valueReference], [number])

    def _check_parameter_name(self, name: str) -> Any:
        variable = self._variables.get(name)
        if variable is None or variable.causality != "parameter":
            raise ValueError(
                f"{self.instance_name}: unknown parameter {name!r}; "
                f"known: {', '.join(sorted(self.parameter_names))}"
            )
        return variable

    def _call(self, what: str, function: Any, *args: Any) -> Any:
        try:
            return function(*args)
        except FMICallException as exc:
            raise ValueError(f"{self.instance_name}: {what} refused: {self._last_log()}") from exc
        except (ctypes.ArgumentError, TypeError) as exc:
            message = f"{self.instance_name}: {what}: expected numbers, got {args!r}"
            raise ValueError(message) from exc

    def _require_alive(self) -> None:
        if not self._alive:
            raise RuntimeError(f"{self.instance_name}: the FMU instance was terminated")

    def _last_log(self) -> str:
        return self._log[-1] if self._log else "(the FMU logged no message)"

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        def on_log(_env: Any, _name: bytes, _status: int, _category: bytes, message: bytes) -> None:
            self._log.append(message.decode("utf-8", "replace"))

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(on_log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        return callbacks


def _c_function(dll: ctypes.CDLL, name: str) -> Any:
    """A fresh function pointer for `name` returning a status (fmpy's own stays as it is)."""
    function = dll[name]
    function.restype = ctypes.c_int
    return function


def _start_as_float(variable: Any) -> float:
    start = variable.start
    if variable.type == "Boolean":
        return 1.0 if str(start).lower() in ("true", "1") else 0.0
    value = float(start)
    if not math.isfinite(value):
        raise ValueError(f"parameter {variable.name!r} has a non-finite start value {start!r}")
    return value
