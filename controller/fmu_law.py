"""A law that is an FMU (``--law fmu:PATH.fmu``): an FMI 2.0 or 3.0 co-simulation FMU run
through FMPy, one ``doStep`` of the sample time per sample (inputs set before it, the output
read after it), so that a controller exported from a modelling tool runs behind the same
guard, in batch, lockstep and real time, as a Python law.

The FMU's variables ``y``, ``y_ref`` and ``u_applied`` (inputs; those it has are set) and ``u``
(its output) are the law's, unless a mapping file (law parameter ``map=PATH.toml``) names
others:

    limits = [-0.3, 0.3]          # optional: u is clipped to them (default +-0.55)
    [inputs]                      # the law's input = the FMU's variable
    y = "dP"
    [outputs]
    u = "u_pod"
    [parameters]                  # the FMU's parameters, set before its initialisation
    K = 3.0

Every other law parameter names an FMU parameter (causality parameter, fixed or tunable)
and sets it, on top of the mapping file's.
"""

import contextlib
import shutil
import weakref
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from bridge.documents import read_document
from bridge.wire import SAMPLE_TIME_S
from controller.laws import DEFAULT_LIMITS, LawError

INPUTS = ("y", "y_ref", "u_applied")
OUTPUT = "u"
MAP_KEYS = {"limits", "inputs", "outputs", "parameters"}
REAL_TYPE = {"2.0": "Real", "3.0": "Float64"}
"""The type of the inputs and the output, by FMI version."""


def _read_map(path: Path) -> dict[str, Any]:
    doc = read_document(path, "FMU mapping file", LawError, "toml")
    unknown = set(doc) - MAP_KEYS
    tables = [doc.get(key, {}) for key in ("inputs", "outputs", "parameters")]
    if unknown or not all(isinstance(t, dict) for t in tables):
        raise LawError(f"FMU mapping file {path}: expected limits = [lo, hi] and the tables "
                       f"[inputs], [outputs], [parameters], got {sorted(doc)}")
    for key, allowed in (("inputs", INPUTS), ("outputs", (OUTPUT,))):
        extra = sorted(set(doc.get(key, {})) - set(allowed))
        if extra:
            raise LawError(f"FMU mapping file {path}: [{key}] {extra}: the law has "
                           f"{list(allowed)}")
    limits = doc.get("limits", DEFAULT_LIMITS)
    if not (isinstance(limits, list | tuple) and len(limits) == 2
            and all(isinstance(v, int | float) for v in limits)):
        raise LawError(f"FMU mapping file {path}: limits = [lo, hi], got {limits!r}")
    return doc


def _parameter_value(name: str, kind: str, value: Any) -> Any:
    """``value`` as the FMU's ``kind`` takes it, or a LawError."""
    if kind in ("Real", "Float64", "Float32"):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif kind == "Boolean":
        ok = isinstance(value, bool)
    elif kind == "String":
        ok = isinstance(value, str)
    else:  # the integer types and enumerations
        ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok:
        raise LawError(f"FMU parameter {name} is {kind}, got {value!r}")
    return value


def _setter_name(version: str, kind: str) -> str:
    if kind == "Enumeration":
        kind = "Integer" if version == "2.0" else "Int64"
    return f"set{kind}"


def _release(fmu: Any, directory: str) -> None:
    """Free the instance and the library and remove the extracted FMU (the finaliser: it
    must not refer to the law)."""
    try:
        if fmu.component:
            # an instance in error may refuse to terminate: it is freed regardless
            with contextlib.suppress(Exception):
                fmu.terminate()
            fmu.freeInstance()
            fmu.component = None
        fmu.freeLibrary()
    finally:
        shutil.rmtree(directory, ignore_errors=True)


class FmuLaw:
    """An FMU co-simulation slave as a law, stepped at the sample time ``ts``."""

    def __init__(self, path: Path, mapping: Path | None = None,
                 params: dict[str, Any] | None = None, ts: float = SAMPLE_TIME_S) -> None:
        from fmpy import extract, platform, platform_tuple, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        if not path.is_file():
            raise LawError(f"FMU law: no file {path}")
        try:
            md = read_model_description(str(path))
        except Exception as exc:
            raise LawError(f"FMU law: {path} is not an FMU (a zip with a valid "
                           f"modelDescription.xml): {type(exc).__name__}: {exc}") from None
        if md.fmiVersion not in REAL_TYPE:
            raise LawError(f"FMU law {path}: FMI {md.fmiVersion}; FMI 2.0 and 3.0 are run")
        if md.coSimulation is None:
            raise LawError(f"FMU law {path}: model exchange only; a law is a co-simulation "
                           f"FMU (it steps itself: doStep at the sample time)")
        self.path, self.ts, self.version = path, ts, md.fmiVersion
        doc = _read_map(mapping) if mapping is not None else {}
        self.limits = tuple(float(v) for v in doc.get("limits", DEFAULT_LIMITS))
        variables = {v.name: v for v in md.modelVariables}
        inputs = doc.get("inputs") or {name: name for name in INPUTS if name in variables}
        output = doc.get("outputs", {}).get(OUTPUT, OUTPUT)
        self._inputs = [(INPUTS.index(law_name), self._real(variables, fmu_name, "input"))
                        for law_name, fmu_name in inputs.items()]
        self._output = self._real(variables, output, "output")
        self._params = self._parameters(variables, {**doc.get("parameters", {}),
                                                    **(params or {})})
        identifier = md.coSimulation.modelIdentifier
        binary = (f"binaries/{platform if self.version == '2.0' else platform_tuple}/"
                  f"{identifier}{_library_extension()}")
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
        if binary not in names:
            has = sorted(n for n in names if n.startswith("binaries/") and not n.endswith("/"))
            raise LawError(f"FMU law {path}: no binary for this platform ({binary}); it has "
                           f"{has or 'none'}")
        directory = extract(str(path))
        slave = FMU2Slave if self.version == "2.0" else FMU3Slave
        try:
            self._fmu = slave(guid=md.guid, unzipDirectory=directory,
                              modelIdentifier=identifier, instanceName=f"law-{identifier}")
        except Exception as exc:
            shutil.rmtree(directory, ignore_errors=True)
            raise LawError(f"FMU law {path}: cannot load its binary: {exc}") from None
        self._close = weakref.finalize(self, _release, self._fmu, directory)
        self._set_real = getattr(self._fmu, f"set{REAL_TYPE[self.version]}")
        self._get_real = getattr(self._fmu, f"get{REAL_TYPE[self.version]}")
        try:
            self._fmu.instantiate()
            self._initialise()
        except Exception as exc:
            self.close()
            raise LawError(f"FMU law {path}: cannot instantiate and initialise it: "
                           f"{type(exc).__name__}: {exc}") from None

    def _real(self, variables: dict, name: str, causality: str) -> int:
        variable = variables.get(name)
        if variable is None:
            have = sorted(v.name for v in variables.values() if v.causality == causality)
            raise LawError(f"FMU law {self.path}: no variable {name!r} (its {causality}s: "
                           f"{have})")
        if variable.causality != causality or variable.type != REAL_TYPE[self.version]:
            raise LawError(f"FMU law {self.path}: {name!r} is a {variable.type} "
                           f"{variable.causality}, the law needs a real {causality}")
        return int(variable.valueReference)

    def _parameters(self, variables: dict, given: dict[str, Any]
                    ) -> list[tuple[str, int, Any]]:
        known = {n: v for n, v in variables.items() if v.causality == "parameter"}
        unknown = sorted(set(given) - set(known))
        if unknown:
            raise LawError(f"FMU law {self.path}: no parameter {unknown}; its parameters: "
                           f"{sorted(known) or 'none'}")
        return [(_setter_name(self.version, known[n].type), int(known[n].valueReference),
                 _parameter_value(n, known[n].type, value)) for n, value in given.items()]

    def _initialise(self) -> None:
        """Parameters, then initialisation at time 0: the FMU's initial state."""
        fmu = self._fmu
        if self.version == "2.0":
            fmu.setupExperiment(startTime=0.0)
        for setter, vr, value in self._params:
            getattr(fmu, setter)([vr], [value])
        if self.version == "2.0":
            fmu.enterInitializationMode()
        else:
            fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        self._samples = 0

    def step(self, y: float, y_ref: float, u_applied: float,
             measurement: np.ndarray) -> float:
        """Inputs, one doStep of ``ts`` from the sample's time, the output after it (the time
        is the samples' count: it goes on when a step fails, as the plant's does)."""
        given = (y, y_ref, u_applied)
        for k, vr in self._inputs:
            self._set_real([vr], [given[k]])
        t = self._samples * self.ts
        self._samples += 1
        self._fmu.doStep(currentCommunicationPoint=t, communicationStepSize=self.ts)
        return float(self._get_real([self._output])[0])

    def reset(self) -> None:
        """The FMU reset and initialised again: its initial state, the parameters it was made
        with."""
        self._fmu.reset()
        self._initialise()

    def close(self) -> None:
        """Free the instance now (else when the law is collected)."""
        self._close()


def _library_extension() -> str:
    from fmpy import sharedLibraryExtension

    return str(sharedLibraryExtension)


def make(path: str, **params: Any) -> FmuLaw:
    """The FMU law of ``fmu:PATH`` (``controller.laws``): law parameter ``map`` is the mapping
    file, every other one an FMU parameter."""
    mapping = params.pop("map", None)
    if mapping is not None and not isinstance(mapping, str):
        raise LawError(f"FMU law: map is a file's path, got {mapping!r}")
    return FmuLaw(Path(path), Path(mapping) if mapping is not None else None, params)
