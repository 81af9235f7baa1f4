"""The plant: a truth-orbit FMU (FMI 2.0 or 3.0 Co-Simulation) behind a small, fast Python interface.

:class:`FmuPlant` opens any FMU that provides the variables the closed loop needs (see
:data:`REQUIRED_INPUTS` / :data:`REQUIRED_OUTPUTS`), whether 3-vectors are FMI 3.0 arrays (``r``) or
FMI 2.0 scalars (``r[1]``, ``r[2]``, ``r[3]``). It talks to the binary through fmpy's low-level slave
classes, but the per-step calls go straight to the ctypes functions with value references resolved
once and buffers reused, which keeps the Python overhead to a few microseconds per step.

All values are SI (m, m/s, m/s^2, s, kg), in the FMU's inertial frame (ECI).

Example:
    >>> from fmu.build import build_fmu
    >>> with FmuPlant(build_fmu(3), {"enable_srp": False}) as plant:   # doctest: +SKIP
    ...     out = plant.step(60.0, u=[0.0, 0.0, 0.0])
    ...     history = plant.propagate(10, 60.0)
"""

from __future__ import annotations

import collections
import ctypes
import itertools
import shutil
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from ctypes import byref, c_bool, c_double, c_int, c_uint32, c_void_p
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from controllers.kernel.units import PlanetConstants
from cosim.world.model_description import resolve_slots
from cosim.world.plant_interface import ALWAYS, FmuInterfaceError, adapter_problems, names, read_model_description

__all__ = [
    "REQUIRED_INPUTS",
    "REQUIRED_OUTPUTS",
    "OPTIONAL_INPUTS",
    "OPTIONAL_OUTPUTS",
    "CONSTANT_NAMES",
    "PlantError",
    "FmuInterfaceError",
    "PlantParameterError",
    "PlantStepError",
    "PlantOutputs",
    "FmuPlant",
]

# The variables come from the one definition of the plant interface (cosim.world.plant_interface.INTERFACE).
#: Inputs the loop writes every step (name -> number of elements).
REQUIRED_INPUTS: Mapping[str, int] = names("input", ALWAYS)
#: Outputs the loop reads every step, in the order of the output buffer.
REQUIRED_OUTPUTS: Mapping[str, int] = names("output", ALWAYS)
#: Used when the FMU has them.
OPTIONAL_INPUTS: Mapping[str, int] = {k: n for k, n in names("input").items() if k not in REQUIRED_INPUTS}
OPTIONAL_OUTPUTS: Mapping[str, int] = {k: n for k, n in names("output").items() if k not in REQUIRED_OUTPUTS}
#: Constants of the model in force, read by :meth:`FmuPlant.read_constants`.
CONSTANT_NAMES = ("mu", "equatorial_radius", "j2", "j3", "rotation_rate")

_STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")
_STATUS_WARNING = 1
_STATUS_FATAL = 4
_LOG_HISTORY = 20
_FLOAT_TYPES = ("Float64", "Real")
_instance_counter = itertools.count(1)


class PlantError(RuntimeError):
    """Base class of the plant adapter's errors."""


class PlantParameterError(ValueError):
    """An unknown parameter name, or a value that does not fit the parameter."""


class PlantStepError(PlantError):
    """A call into the FMU failed (doStep, initialization, ...).

    Attributes:
        time: plant time [s] at the start of the failed call.
        status: the FMI status code (3 = error, 4 = fatal).
        function: the FMI function that failed.
        fmu_message: the last message the FMU logged (empty if none).
    """

    def __init__(self, function: str, time: float, status: int, fmu_message: str):
        label = _STATUS_LABELS[status] if 0 <= status < len(_STATUS_LABELS) else "illegal status"
        detail = f": {fmu_message}" if fmu_message else ""
        super().__init__(f"{function} failed at t = {time:.3f} s with status {status} ({label}){detail}")
        self.function = function
        self.time = time
        self.status = status
        self.fmu_message = fmu_message


class PlantOutputs:
    """The plant's outputs at one communication point (SI units, ECI). Arrays are private copies.

    Attributes:
        time: simulation time [s].
        r, v: position [m] and velocity [m/s], shape (3,).
        a_natural: total natural acceleration [m/s^2]; a_drag, a_srp its drag and SRP parts.
        a_gravity, a_third_body: gravity and Sun/Moon parts, or None if the FMU lacks them.
        r_bf, sun_direction: body-fixed position [m] and the unit Sun direction (inertial), or None.
        altitude: geodetic altitude [m]; density: atmospheric density [kg/m^3].
        mass: spacecraft mass [kg]; delta_v: integral of |u| dt [m/s].
    """

    __slots__ = ("_layout", "_values", "time")

    def __init__(self, time: float, values: np.ndarray, layout: Mapping[str, slice]):
        self.time = time
        self._values = values
        self._layout = layout

    def _get(self, name: str) -> np.ndarray | None:
        where = self._layout.get(name)
        return None if where is None else self._values[where]

    def _scalar(self, name: str) -> float:
        return float(self._values[self._layout[name]][0])

    r = property(lambda self: self._values[0:3], doc="position [m]")
    v = property(lambda self: self._values[3:6], doc="velocity [m/s]")
    a_natural = property(lambda self: self._values[6:9], doc="natural acceleration [m/s^2]")
    a_drag = property(lambda self: self._values[9:12], doc="drag acceleration [m/s^2]")
    a_srp = property(lambda self: self._values[12:15], doc="SRP acceleration [m/s^2]")
    altitude = property(lambda self: float(self._values[15]), doc="geodetic altitude [m]")
    density = property(lambda self: float(self._values[16]), doc="density [kg/m^3]")
    mass = property(lambda self: float(self._values[17]), doc="mass [kg]")
    delta_v = property(lambda self: float(self._values[18]), doc="accumulated delta-v [m/s]")
    a_gravity = property(lambda self: self._get("a_gravity"), doc="gravity acceleration [m/s^2] or None")
    a_third_body = property(lambda self: self._get("a_third_body"), doc="Sun+Moon acceleration or None")
    r_bf = property(lambda self: self._get("r_bf"), doc="position in the body-fixed frame [m] or None")
    sun_direction = property(lambda self: self._get("sun_direction"), doc="unit vector to the Sun (inertial) or None")

    @property
    def state(self) -> np.ndarray:
        """[r, v], shape (6,)."""
        return self._values[0:6].copy()

    def as_dict(self) -> dict[str, float | np.ndarray]:
        out: dict[str, float | np.ndarray] = {"time": self.time}
        for name, where in self._layout.items():
            value = self._values[where]
            out[name] = float(value[0]) if value.size == 1 else value
        return out

    def __repr__(self) -> str:
        return f"PlantOutputs(time={self.time:.3f}, altitude={self.altitude:.1f}, r={self.r}, v={self.v})"


class _Fmi3Calls:
    """The raw FMI 3.0 entry points the hot path uses, with fixed ctypes signatures."""

    def __init__(self, dll):
        vr_p, dbl_p = ctypes.POINTER(c_uint32), ctypes.POINTER(c_double)
        self.set_real = dll.fmi3SetFloat64
        self.set_real.argtypes = [c_void_p, vr_p, ctypes.c_size_t, dbl_p, ctypes.c_size_t]
        self.get_real = dll.fmi3GetFloat64
        self.get_real.argtypes = [c_void_p, vr_p, ctypes.c_size_t, dbl_p, ctypes.c_size_t]
        self.do_step = dll.fmi3DoStep
        b_p = ctypes.POINTER(c_bool)
        self.do_step.argtypes = [c_void_p, c_double, c_double, c_bool, b_p, b_p, b_p, dbl_p]
        for f in (self.set_real, self.get_real, self.do_step):
            f.restype = c_int
        self._flags = (c_bool(), c_bool(), c_bool(), c_double())
        self._flag_refs = tuple(byref(x) for x in self._flags)

    def step(self, instance, t: float, h: float) -> int:
        return self.do_step(instance, t, h, True, *self._flag_refs)


class _Fmi2Calls:
    """The raw FMI 2.0 entry points the hot path uses."""

    def __init__(self, dll):
        vr_p, dbl_p = ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(c_double)
        self._set = dll.fmi2SetReal
        self._set.argtypes = [c_void_p, vr_p, ctypes.c_size_t, dbl_p]
        self._get = dll.fmi2GetReal
        self._get.argtypes = [c_void_p, vr_p, ctypes.c_size_t, dbl_p]
        self.do_step = dll.fmi2DoStep
        self.do_step.argtypes = [c_void_p, c_double, c_double, c_int]
        for f in (self._set, self._get, self.do_step):
            f.restype = c_int

    def set_real(self, instance, vrs, nvr, values, n_values) -> int:
        return self._set(instance, vrs, nvr, values)

    def get_real(self, instance, vrs, nvr, values, n_values) -> int:
        return self._get(instance, vrs, nvr, values)

    def step(self, instance, t: float, h: float) -> int:
        return self.do_step(instance, t, h, 1)


class FmuPlant:
    """A truth-orbit FMU as a steppable plant.

    Args:
        path: a ``.fmu`` archive or an unpacked FMU directory (FMI 2.0 or 3.0 Co-Simulation).
        parameters: start values by variable name (scalars, 3-sequences for vectors, bools, ints).
            They are applied at every (re-)initialization.
        instance_name: FMI instance name; unique by default.
        start_time: simulation time at initialization [s].

    Raises:
        FmuInterfaceError: the FMU lacks required variables (the message lists all of them).
        PlantParameterError: an unknown parameter name or a badly shaped value.
        PlantStepError: instantiation or initialization failed in the FMU.
    """

    def __init__(
        self,
        path: str | Path,
        parameters: Mapping[str, float | Sequence[float] | bool | int] | None = None,
        instance_name: str | None = None,
        start_time: float = 0.0,
    ):
        from fmpy import extract

        self._closed = True
        self._fatal = False
        self._temp_dir: str | None = None
        path = Path(path).resolve()
        if path.is_dir():
            unzip_dir = path
        elif path.is_file():
            self._temp_dir = tempfile.mkdtemp(prefix="fmuplant-")
            try:
                unzip_dir = Path(extract(path, unzipdir=self._temp_dir))
            except (zipfile.BadZipFile, OSError, ValueError) as exc:
                self._remove_temp_dir()
                raise FmuInterfaceError(f"{path} is not an FMU (not a readable zip archive: {exc})") from None
            except BaseException:  # Ctrl-C or a terminating signal while unpacking: leave no copy behind
                self._remove_temp_dir()
                raise
        else:
            raise FileNotFoundError(f"no FMU at {path}")
        self.path = path
        try:
            md = read_model_description(unzip_dir, shown_as=path)  # checked for consistency first
            if not md.fmiVersion.startswith(("2", "3")):
                raise FmuInterfaceError(
                    f"{path} is an FMI {md.fmiVersion} FMU; the plant adapter reads FMI 2.0 and 3.0"
                )
            self._setup(unzip_dir, md, parameters, instance_name, start_time)
        except BaseException:
            self.close()  # frees an instance whose initialization failed, and the unpacked copy
            raise

    # --- construction ------------------------------------------------------------------------------
    def _setup(self, unzip_dir: Path, md, parameters, instance_name, start_time: float) -> None:
        self.fmi_version = 3 if md.fmiVersion.startswith("3") else 2
        if md.coSimulation is None:
            raise FmuInterfaceError(f"{unzip_dir} has no Co-Simulation interface")
        self.model_description = md
        self._slots = resolve_slots(md)
        units = {unit.name: unit.baseUnit for unit in md.unitDefinitions if unit.baseUnit is not None}
        problems = adapter_problems(self._slots, units)
        if problems:
            raise FmuInterfaceError(f"{md.modelName} cannot drive the loop: " + "; ".join(problems))
        self._parameters: dict[str, float | Sequence[float] | bool | int] = {}
        self._check_parameters(parameters or {})
        self._parameters.update(parameters or {})
        self._start_time = float(start_time)
        self._messages: collections.deque[str] = collections.deque(maxlen=_LOG_HISTORY)
        self._make_buffers()
        name = instance_name or f"{md.coSimulation.modelIdentifier}_{next(_instance_counter)}"
        try:
            self._instantiate(unzip_dir, md, name)
        except Exception as exc:  # fmpy raises a bare Exception (or OSError) when the binary or instance fails
            raise FmuInterfaceError(
                f"cannot load {self.path}: {md.modelName} ({md.coSimulation.modelIdentifier}, FMI {md.fmiVersion}) "
                f"did not instantiate: {type(exc).__name__}: {str(exc).replace(str(unzip_dir), '<fmu>')}; "
                f"FMU log: {self.last_message or '(empty)'}"
            ) from None
        self._closed = False
        self._initialize()

    def _make_buffers(self) -> None:
        self._has_density_scale = "density_scale" in self._slots
        inputs = ["u"] + (["density_scale"] if self._has_density_scale else [])
        self._in_vrs, self._in_nvr, self._in_count = self._vr_array(inputs)
        self._in_values = (c_double * self._in_count)(*([0.0] * 3 + [1.0] * (self._in_count - 3)))
        outputs = list(REQUIRED_OUTPUTS) + [n for n in OPTIONAL_OUTPUTS if n in self._slots]
        self._out_vrs, self._out_nvr, self._out_count = self._vr_array(outputs)
        self._out_values = (c_double * self._out_count)()
        self._out_view = np.frombuffer(self._out_values, dtype=float)
        self._layout: dict[str, slice] = {}
        offset = 0
        for name in outputs:
            size = self._slots[name].size
            self._layout[name] = slice(offset, offset + size)
            offset += size

    def _vr_array(self, names: Sequence[str]):
        refs = [vr for name in names for vr in self._slots[name].value_references]
        count = sum(self._slots[name].size for name in names)
        vr_type = c_uint32 if self.fmi_version == 3 else ctypes.c_uint
        return (vr_type * len(refs))(*refs), len(refs), count

    def _log(self, status: int, message: bytes | str) -> None:
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        self._messages.append(text)

    def _instantiate(self, unzip_dir: Path, md, instance_name: str) -> None:
        kwargs = dict(
            guid=md.guid,
            unzipDirectory=str(unzip_dir),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        if self.fmi_version == 3:
            from fmpy.fmi3 import FMU3Slave

            self._slave = FMU3Slave(**kwargs)
            self._slave.instantiate(
                loggingOn=True, logMessage=lambda env, status, category, message: self._log(status, message)
            )
            self._calls: _Fmi3Calls | _Fmi2Calls = _Fmi3Calls(self._slave.dll)
        else:
            from fmpy.fmi1 import calloc, free
            from fmpy.fmi2 import (
                FMU2Slave,
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )
            from fmpy.logging import addLoggerProxy

            self._slave = FMU2Slave(**kwargs)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(
                lambda env, name, status, category, message: self._log(status, message)
            )
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(callbacks))  # formats the variadic message in C
            self._fmi2_callbacks = callbacks
            self._slave.instantiate(callbacks=callbacks, loggingOn=True)
            self._calls = _Fmi2Calls(self._slave.dll)
        self._instance = self._slave.component

    # --- initialization ----------------------------------------------------------------------------
    def _fmi_call(self, function: str, call) -> None:
        """Run a high-level fmpy call, converting its exception into a PlantStepError with the log."""
        from fmpy.fmi1 import FMICallException

        try:
            call()
        except FMICallException as exc:
            raise self._failure(function, exc.status) from None

    def _failure(self, function: str, status: int) -> PlantStepError:
        """The error of a failed call; after fmi2Fatal/fmi3Fatal the instance is never called again (see close)."""
        self._fatal = self._fatal or status >= _STATUS_FATAL
        return PlantStepError(function, self._time_or_start(), status, self.last_message)

    def _time_or_start(self) -> float:
        return getattr(self, "_time", self._start_time)

    def _initialize(self) -> None:
        self._messages.clear()
        self._time = self._start_time
        if self.fmi_version == 3:
            self._fmi_call(
                "fmi3EnterInitializationMode", lambda: self._slave.enterInitializationMode(startTime=self._start_time)
            )
        else:
            self._fmi_call("fmi2SetupExperiment", lambda: self._slave.setupExperiment(startTime=self._start_time))
            self._fmi_call("fmi2EnterInitializationMode", self._slave.enterInitializationMode)
        for name, value in self._parameters.items():
            self._set_variable(name, value)
        self._fmi_call(f"fmi{self.fmi_version}ExitInitializationMode", self._slave.exitInitializationMode)
        self._in_values[0:3] = [0.0, 0.0, 0.0]
        if self._has_density_scale:
            self._in_values[3] = self._read_floats("density_scale")[0]
        self._read_outputs()

    def _check_parameters(self, parameters: Mapping[str, float | Sequence[float] | bool | int]) -> None:
        unknown = [name for name in parameters if name not in self._slots]
        if unknown:
            known = ", ".join(sorted(n for n, s in self._slots.items() if s.causality == "parameter"))
            raise PlantParameterError(f"unknown parameter(s) {unknown}; the FMU's parameters are: {known}")
        for name, value in parameters.items():
            slot = self._slots[name]
            if slot.causality not in ("parameter", "input"):
                raise PlantParameterError(f"'{name}' has causality '{slot.causality}' and cannot be set")
            if np.size(value) != slot.size:
                raise PlantParameterError(f"'{name}' needs {slot.size} value(s), got {np.size(value)}")

    def _set_variable(self, name: str, value) -> None:
        slot = self._slots[name]
        values = np.atleast_1d(np.asarray(value)).ravel().tolist()
        vrs = list(slot.value_references)
        if slot.type in _FLOAT_TYPES:
            values = [float(v) for v in values]
            if self.fmi_version == 3:
                self._fmi_call("fmi3SetFloat64", lambda: self._slave.setFloat64(vrs, values))
            else:
                self._fmi_call("fmi2SetReal", lambda: self._slave.setReal(vrs, values))
        elif slot.type == "Boolean":
            values = [bool(v) for v in values]
            setter = self._slave.setBoolean
            self._fmi_call(f"fmi{self.fmi_version}SetBoolean", lambda: setter(vrs, values))
        elif slot.type in ("Int32", "Integer"):
            if any(float(v) != int(v) for v in values):
                raise PlantParameterError(f"'{name}' is an integer parameter, got {value!r}")
            values = [int(v) for v in values]
            setter = self._slave.setInt32 if self.fmi_version == 3 else self._slave.setInteger
            self._fmi_call(f"fmi{self.fmi_version}SetInteger", lambda: setter(vrs, values))
        else:
            raise PlantParameterError(f"'{name}' has unsupported type {slot.type}")

    def _read_floats(self, name: str) -> list[float]:
        slot = self._slots[name]
        if self.fmi_version == 3:
            return self._slave.getFloat64(list(slot.value_references), nValues=slot.size)
        return self._slave.getReal(list(slot.value_references))

    # --- public API --------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Current simulation time [s]."""
        return self._time

    @property
    def parameters(self) -> dict[str, float | Sequence[float] | bool | int]:
        """The parameters applied at (re-)initialization (a copy)."""
        return dict(self._parameters)

    @property
    def variable_names(self) -> tuple[str, ...]:
        """Names of all the FMU's variables (FMI 2.0 array elements ``x[i]`` under their base name ``x``)."""
        return tuple(self._slots)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the FMU's parameters (causality ``parameter``), settable via the constructor or reset."""
        return tuple(name for name, slot in self._slots.items() if slot.causality == "parameter")

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the FMU's inputs (``u``, and ``density_scale`` if present)."""
        return tuple(name for name, slot in self._slots.items() if slot.causality == "input")

    @property
    def last_message(self) -> str:
        """The last message the FMU logged ('' if none since the last initialization)."""
        return self._messages[-1] if self._messages else ""

    @property
    def has_density_scale(self) -> bool:
        return self._has_density_scale

    @property
    def density_scale(self) -> float | None:
        """The density multiplier the current outputs were computed with (None without that input)."""
        return float(self._in_values[3]) if self._has_density_scale else None

    def step(
        self, h: float, u: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0), density_scale: float | None = None
    ) -> PlantOutputs:
        """Advance one communication step with u and density_scale held constant.

        Args:
            h: communication step [s], > 0.
            u: thrust acceleration in ECI [m/s^2], shape (3,).
            density_scale: multiplier on the density; None keeps the last value (initially the FMU's).

        Returns:
            The outputs at the end of the step.

        Raises:
            PlantStepError: the FMU rejected the step (re-entry, NaN input, integration failure ...);
                the plant must then be :meth:`reset`.
        """
        self._check_open()
        values = self._in_values
        values[0], values[1], values[2] = u
        if density_scale is not None:
            if not self._has_density_scale:
                raise FmuInterfaceError("this FMU has no input 'density_scale'")
            values[3] = density_scale
        status = self._calls.set_real(self._instance, self._in_vrs, self._in_nvr, values, self._in_count)
        if status > _STATUS_WARNING:
            raise self._failure(f"fmi{self.fmi_version}SetFloat64(u)", status)
        status = self._calls.step(self._instance, self._time, h)
        if status > _STATUS_WARNING:
            raise self._failure(f"fmi{self.fmi_version}DoStep", status)
        self._time += h
        return self._read_outputs()

    def _read_outputs(self) -> PlantOutputs:
        if self._closed:
            raise PlantError("the plant is closed")
        status = self._calls.get_real(self._instance, self._out_vrs, self._out_nvr, self._out_values, self._out_count)
        if status > _STATUS_WARNING:
            raise self._failure(f"fmi{self.fmi_version}GetFloat64", status)
        return PlantOutputs(self._time, self._out_view.copy(), self._layout)

    def outputs(self) -> PlantOutputs:
        """The outputs at the current time without stepping (valid right after initialization)."""
        return self._read_outputs()

    def propagate(self, n_steps: int, h: float, u: ArrayLike | None = None) -> dict[str, np.ndarray]:
        """Take n_steps steps of h seconds; u is None (coast), shape (3,) or shape (n_steps, 3).

        Returns:
            Arrays over the n_steps + 1 communication points (the current one first): ``time`` (n+1,),
            vectors (n+1, 3) and scalars (n+1,), keyed like :class:`PlantOutputs`.
        """
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        controls = np.zeros((n_steps, 3)) if u is None else np.broadcast_to(np.asarray(u, float), (n_steps, 3))
        table = np.empty((n_steps + 1, self._out_count))
        times = np.empty(n_steps + 1)
        self._read_outputs()
        table[0] = self._out_view
        times[0] = self._time
        for k in range(n_steps):
            self.step(h, controls[k])
            table[k + 1] = self._out_view
            times[k + 1] = self._time
        result = {"time": times}
        for name, where in self._layout.items():
            column = table[:, where]
            result[name] = column[:, 0].copy() if column.shape[1] == 1 else column.copy()
        return result

    def reset(self, parameters: Mapping[str, float | Sequence[float] | bool | int] | None = None) -> PlantOutputs:
        """Reset the FMU to t = start_time and re-initialize.

        Args:
            parameters: updates merged into the parameters given so far (kept for later resets).

        Returns:
            The outputs at the initial state.
        """
        self._check_open()
        if parameters:
            self._check_parameters(parameters)
        self._fmi_call(f"fmi{self.fmi_version}Reset", self._slave.reset)
        self._parameters.update(parameters or {})
        self._initialize()
        return self.outputs()

    def read_constants(self) -> PlanetConstants:
        """The central-body constants in force in the FMU (mu, R, J2, J3, rotation rate)."""
        missing = [name for name in CONSTANT_NAMES if name not in self._slots]
        if missing:
            raise FmuInterfaceError(f"the FMU does not expose the constant(s) {missing}")
        values = {name: self._read_floats(name)[0] for name in CONSTANT_NAMES}
        return PlanetConstants(name=f"{self.model_description.modelName} gravity model", **values)

    def read(self, name: str) -> float | np.ndarray:
        """Current value of any Float64/Real variable by name (slow path; for diagnostics and tests)."""
        if name not in self._slots:
            raise PlantParameterError(f"unknown variable '{name}'")
        values = self._read_floats(name)
        return values[0] if len(values) == 1 else np.asarray(values)

    def _check_open(self) -> None:
        if self._closed:
            raise PlantError("the plant is closed")
        if self._fatal:
            raise PlantError("the plant failed fatally (FMI status fatal): it takes no further call")

    def close(self) -> None:
        """Free the FMU instance and remove the unpacked copy (idempotent).

        After a call returned fatal, the instance is left alone: FMI 2.0 (2.1.3) and 3.0 allow no further
        call on any instance then, and PythonFMU 0.7, for one, has already released the Python objects its
        fmi2FreeInstance would release a second time (a crash of the interpreter later, in its garbage
        collector). The instance's memory is lost; the unpacked copy is still removed.
        """
        if not self._closed:
            self._closed = True
            if not self._fatal:
                try:
                    self._slave.terminate()
                except Exception:  # an instance in the error state may refuse; free it anyway
                    pass
                self._slave.freeInstance()
        self._remove_temp_dir()

    def _remove_temp_dir(self) -> None:
        if self._temp_dir is not None:
            shutil.rmtree(self._temp_dir, ignore_errors=True)
            self._temp_dir = None

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # never raise from a finalizer
            pass


_PROBE_ERRORS: dict[str, type[Exception]] = {
    "FmuInterfaceError": FmuInterfaceError,
    "PlantParameterError": PlantParameterError,
    "PlantStepError": FmuInterfaceError,  # the FMU refused to start: a bad plant or bad input, exit status 2
    "PlantError": FmuInterfaceError,
    "FileNotFoundError": FileNotFoundError,
}
_PROBE_CODE = (
    "import json, sys\n"
    "from cosim.world.plant import probe_here\n"
    "print(json.dumps(probe_here(sys.argv[1], *json.loads(sys.argv[2]))))\n"
)


def probe_here(path: str | Path, parameters: Mapping[str, object], *also: Mapping[str, object]) -> dict:
    """Open the FMU, initialise it with each parameter set (those it exposes; r0 and v0 required), and close it.

    Returns what the run needs to know (its parameters and inputs), or ``{"error": ..., "message": ...}``.
    """
    try:
        with FmuPlant(path, instance_name="probe") as plant:
            known = set(plant.parameter_names)
            missing = sorted({"r0", "v0"} - known)
            if missing:
                raise FmuInterfaceError(f"{path} has no parameter(s) {', '.join(missing)} for the initial state")
            for values in (parameters, *also):
                try:
                    plant.reset(parameters={k: v for k, v in values.items() if k in known})  # type: ignore[misc]
                except PlantStepError as exc:
                    message = f"plant {path} does not initialise with the run's parameters: {exc}"
                    return {"error": "FmuInterfaceError", "message": message}
            return {
                "parameters": sorted(known),
                "inputs": list(plant.input_names),
                "has_density_scale": plant.has_density_scale,
            }
    except (FmuInterfaceError, PlantParameterError, PlantError, FileNotFoundError) as exc:
        return {"error": type(exc).__name__, "message": str(exc)}


def probe_fmu(
    path: str | Path,
    parameters: Mapping[str, object],
    *,
    isolate: bool,
    timeout_s: float = 120.0,
    also: Sequence[Mapping[str, object]] = (),
) -> dict:
    """Check an FMU before a run: interface, binary, instantiation and initialisation with the run's parameters
    (``parameters``, then each set of ``also``: the commissioning's, whose forces may differ).

    With ``isolate`` the FMU is first loaded in a child process, so that a damaged binary (a truncated
    shared library raises SIGBUS when it is mapped) ends that process with a clear message instead of
    killing the run without one. Raises the adapter's own errors (:class:`FmuInterfaceError`, ...).
    """
    import json
    import signal
    import subprocess
    import sys

    sets = [dict(parameters), *map(dict, also)]
    if not isolate:
        result = probe_here(path, *sets)
    else:
        root = Path(__file__).resolve().parents[2]
        try:
            done = subprocess.run(
                [sys.executable, "-c", _PROBE_CODE, str(path), json.dumps(sets)],
                capture_output=True,
                text=True,
                timeout=timeout_s,
                cwd=root,
            )
        except subprocess.TimeoutExpired:
            raise FmuInterfaceError(f"loading {path} did not finish within {timeout_s:g} s") from None
        if done.returncode < 0:
            name = signal.Signals(-done.returncode).name
            raise FmuInterfaceError(
                f"loading {path} crashed a test process ({name}): its binary is damaged or not built for this platform"
            )
        try:
            result = json.loads(done.stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise FmuInterfaceError(f"loading {path} failed in a test process: {tail}") from None
    if "error" in result:
        raise _PROBE_ERRORS.get(result["error"], FmuInterfaceError)(result["message"])
    return result
