"""A grid as a case file: buses, branches, loads, shunts, generators and their dynamic models.

The case file is TOML a person can read and edit: the case's name, base and source first, then
one array per kind of element (an element a line), values
in the units a PSS/E or MATPOWER user expects (MW, Mvar, kV, pu on the system base for branch
impedances, degrees). Importers (``tools.cases``) write it; ``read_case`` checks it whole and
names the element and field of anything wrong, so a bad file fails before any run starts.
``Case.network()`` turns it into the admittance model the power flow solves.
"""

import math
from dataclasses import asdict, dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from bridge.documents import read_document
from emulator.network import Branch, Generator, Network

FORMAT_VERSION = 1
"""The case file's format; a reader refuses a newer one rather than misreading it."""

BUS_KINDS = ("pq", "pv", "slack", "isolated")
KUNDUR_UPFC = "kundur-upfc"
"""The bench's own plant's case: ``--case kundur-upfc`` runs the Kundur plant with its UPFC."""


class CaseError(ValueError):
    """A case file that cannot be read, or that describes no runnable grid."""


@dataclass(frozen=True)
class Bus:
    number: int
    name: str = ""
    base_kv: float = 0.0
    kind: str = "pq"
    """pq, pv, slack or isolated (PSS/E IDE 1-4)."""
    vm: float = 1.0
    """Voltage magnitude the file carries (pu): the power flow's starting point."""
    va_deg: float = 0.0
    area: int = 1
    zone: int = 1


@dataclass(frozen=True)
class CaseBranch:
    """A line or a two-winding transformer, impedances in pu on the system base.

    ``tap`` and ``shift_deg`` are the off-nominal ratio and phase shift at the from end;
    ``g_from``..``b_to`` shunts at either end (line shunts, magnetising admittance)."""

    name: str
    from_bus: int
    to_bus: int
    r: float
    x: float
    b: float = 0.0
    tap: float = 1.0
    shift_deg: float = 0.0
    g_from: float = 0.0
    b_from: float = 0.0
    g_to: float = 0.0
    b_to: float = 0.0
    rate_mva: float = 0.0
    transformer: bool = False
    in_service: bool = True


@dataclass(frozen=True)
class Load:
    """A ZIP load: constant power (p, q), constant current (ip, iq at 1 pu) and constant
    admittance (yp, yq at 1 pu, yq > 0 inductive) parts, MW and Mvar."""

    bus: int
    id: str = "1"
    p_mw: float = 0.0
    q_mvar: float = 0.0
    ip_mw: float = 0.0
    iq_mvar: float = 0.0
    yp_mw: float = 0.0
    yq_mvar: float = 0.0
    in_service: bool = True


@dataclass(frozen=True)
class Shunt:
    """A fixed shunt, MW and Mvar drawn at 1 pu (b > 0 capacitive, as in PSS/E)."""

    bus: int
    id: str = "1"
    g_mw: float = 0.0
    b_mvar: float = 0.0
    in_service: bool = True


@dataclass(frozen=True)
class CaseGenerator:
    bus: int
    id: str = "1"
    p_mw: float = 0.0
    q_mvar: float = 0.0
    q_max_mvar: float = 9999.0
    q_min_mvar: float = -9999.0
    v_set_pu: float = 1.0
    mbase_mva: float = 100.0
    p_max_mw: float = 9999.0
    p_min_mw: float = -9999.0
    in_service: bool = True
    r_source: float = 0.0
    x_source: float = 0.0
    """The machine's source impedance (PSS/E ZSORCE, pu on mbase_mva): a classical machine's
    transient reactance, a detailed machine's armature resistance."""


@dataclass(frozen=True)
class DynamicModel:
    """One dynamic model record (a machine, exciter, governor or stabiliser) of a generator,
    its parameters by the model's usual names; ``line`` is where the source file had it."""

    model: str
    bus: int
    id: str
    params: dict[str, float]
    line: int = 0


@dataclass(frozen=True)
class Case:
    name: str
    s_base_mva: float = 100.0
    frequency_hz: float = 60.0
    buses: tuple[Bus, ...] = ()
    branches: tuple[CaseBranch, ...] = ()
    loads: tuple[Load, ...] = ()
    shunts: tuple[Shunt, ...] = ()
    generators: tuple[CaseGenerator, ...] = ()
    dynamics: tuple[DynamicModel, ...] = ()
    upfc_branch: str = ""
    """The branch the UPFC's series converter sits on (empty: no UPFC)."""
    source: str = ""
    licence: str = ""
    notes: tuple[str, ...] = ()
    """What the importer assumed or left out, for the user to read."""

    def __post_init__(self) -> None:
        _check(self)

    def bus(self, ref: int | str) -> Bus:
        """A bus by number or by name."""
        for bus in self.buses:
            if bus.number == ref or (isinstance(ref, str) and bus.name.strip() == ref.strip()):
                return bus
        raise CaseError(f"case {self.name}: no bus {ref!r}")

    def branch(self, name: str) -> CaseBranch:
        for br in self.branches:
            if br.name == name:
                return br
        raise CaseError(f"case {self.name}: no branch {name!r}")

    def network(self) -> Network:
        """The in-service grid as the power flow's admittance model (isolated buses and
        whatever touches them left out, generators at one bus merged into one)."""
        live = {b.number for b in self.buses if b.kind != "isolated"}
        base = self.s_base_mva
        branches = tuple(
            Branch(br.name, br.from_bus, br.to_bus, br.r, br.x, br.b, tap=br.tap,
                   shift_deg=br.shift_deg, g_from=br.g_from, b_from=br.b_from, g_to=br.g_to,
                   b_to=br.b_to)
            for br in self.branches
            if br.in_service and br.from_bus in live and br.to_bus in live)
        load_p: dict[int, float] = {}
        load_q: dict[int, float] = {}
        for load in self.loads:
            if load.in_service and load.bus in live:
                vm = self.bus(load.bus).vm
                # the I and Y parts as constant power at the file's voltage, as ANDES does
                p = load.p_mw + load.ip_mw * vm + load.yp_mw * vm**2
                q = load.q_mvar + load.iq_mvar * vm + load.yq_mvar * vm**2
                load_p[load.bus] = load_p.get(load.bus, 0.0) + p / base
                load_q[load.bus] = load_q.get(load.bus, 0.0) + q / base
        shunt_y: dict[int, complex] = {}
        for sh in self.shunts:
            if sh.in_service and sh.bus in live:
                shunt_y[sh.bus] = shunt_y.get(sh.bus, 0j) + complex(sh.g_mw, sh.b_mvar) / base
        generators = []
        for bus in self.buses:
            if bus.kind not in ("pv", "slack"):
                continue
            units = [g for g in self.generators if g.bus == bus.number and g.in_service]
            if not units:
                continue
            generators.append(Generator(
                "+".join(f"{g.bus}-{g.id}" for g in units), bus.number,
                sum(g.p_mw for g in units) / base, units[0].v_set_pu, bus.kind == "slack",
                bus.va_deg))
        return Network(
            tuple(b.number for b in self.buses if b.number in live), branches,
            tuple(generators), load_p, load_q,
            {bus: y.imag for bus, y in shunt_y.items()},
            shunt_g={bus: y.real for bus, y in shunt_y.items() if y.real != 0.0})


_TABLES = (("bus", "buses", Bus), ("branch", "branches", CaseBranch), ("load", "loads", Load),
           ("shunt", "shunts", Shunt), ("generator", "generators", CaseGenerator),
           ("dynamic", "dynamics", DynamicModel))


def _check(case: Case) -> None:
    numbers = [b.number for b in case.buses]
    if len(set(numbers)) != len(numbers):
        dup = sorted({n for n in numbers if numbers.count(n) > 1})
        raise CaseError(f"case {case.name}: bus numbers used twice: {dup[:10]}")
    known = set(numbers)
    for bus in case.buses:
        if bus.kind not in BUS_KINDS:
            raise CaseError(f"case {case.name}: bus {bus.number}: kind {bus.kind!r} is not one "
                            f"of {', '.join(BUS_KINDS)}")
        _finite(case, f"bus {bus.number}", bus)
    names = [br.name for br in case.branches]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise CaseError(f"case {case.name}: branch names used twice: {twice[:10]}")
    for br in case.branches:
        where = f"branch {br.name}"
        _finite(case, where, br)
        for end in (br.from_bus, br.to_bus):
            if end not in known:
                raise CaseError(f"case {case.name}: {where}: bus {end} does not exist")
        if br.x == 0.0 and br.r == 0.0:
            raise CaseError(f"case {case.name}: {where}: zero impedance (r = x = 0)")
        if not br.tap > 0.0:
            raise CaseError(f"case {case.name}: {where}: tap {br.tap} is not positive")
    for kind, items in (("load", case.loads), ("shunt", case.shunts),
                        ("generator", case.generators)):
        for item in items:
            where = f"{kind} {item.bus}-{item.id}"
            _finite(case, where, item)
            if item.bus not in known:
                raise CaseError(f"case {case.name}: {where}: bus {item.bus} does not exist")
    for dyn in case.dynamics:
        if dyn.bus not in known:
            raise CaseError(f"case {case.name}: {dyn.model} {dyn.bus}-{dyn.id}: bus "
                            f"{dyn.bus} does not exist")
    slacks = [b for b in case.buses if b.kind == "slack"]
    if case.buses and not slacks:
        raise CaseError(f"case {case.name}: no slack bus")
    if case.upfc_branch and case.upfc_branch not in names:
        raise CaseError(f"case {case.name}: upfc_branch {case.upfc_branch!r} is not a branch")


def _finite(case: Case, where: str, item: Any) -> None:
    for f in fields(item):
        value = getattr(item, f.name)
        if isinstance(value, float) and not np.isfinite(value):
            raise CaseError(f"case {case.name}: {where}: {f.name} = {value} is not finite")


def case_to_dict(case: Case) -> dict[str, Any]:
    """The case as the case file's tables (defaults left out to keep files short)."""
    head = {"format": FORMAT_VERSION, "name": case.name, "s_base_mva": case.s_base_mva,
            "frequency_hz": case.frequency_hz}
    for key in ("upfc_branch", "source", "licence"):
        if getattr(case, key):
            head[key] = getattr(case, key)
    if case.notes:
        head["notes"] = list(case.notes)
    out: dict[str, Any] = dict(head)
    for table, attr, cls in _TABLES:
        defaults = {f.name: f.default for f in fields(cls)}
        rows = []
        for item in getattr(case, attr):
            rows.append({k: v for k, v in asdict(item).items()
                         if k in ("bus", "number", "name", "model", "id", "params")
                         or v != defaults[k]})
        if rows:
            out[table] = rows
    return out


def write_case(case: Case, path: Path) -> None:
    """The case as a case file at ``path`` (CaseError when it cannot be written)."""
    try:
        Path(path).write_text(tomli_w.dumps(case_to_dict(case)))
    except OSError as exc:
        raise CaseError(f"cannot write case file {path}: {exc.strerror}") from None


def case_from_dict(data: dict[str, Any], where: str = "case") -> Case:
    """A case from the case file's tables; unknown tables and fields are errors (a typo
    must not silently fall back to a default)."""
    if not isinstance(data, dict):
        raise CaseError(f"{where}: not a table of case data")
    tables = {t for t, _, _ in _TABLES}
    head = {k: v for k, v in data.items() if k not in tables}
    version = head.pop("format", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise CaseError(f"{where}: case format {version}; this version reads {FORMAT_VERSION}")
    allowed = {"name", "s_base_mva", "frequency_hz", "upfc_branch", "source", "licence",
               "notes"}
    if set(head) - allowed:
        raise CaseError(f"{where}: unknown fields or tables {sorted(set(head) - allowed)}")
    if "name" not in head:
        raise CaseError(f"{where}: the case has no name")
    head["notes"] = tuple(head.get("notes", ()))
    parts: dict[str, Any] = {}
    for table, attr, cls in _TABLES:
        names = {f.name: f for f in fields(cls)}
        items = []
        for k, row in enumerate(data.get(table, ())):
            at = f"{where}: [[{table}]] #{k + 1}"
            if not isinstance(row, dict):
                raise CaseError(f"{at}: not a table")
            bad = set(row) - set(names)
            if bad:
                raise CaseError(f"{at}: unknown fields {sorted(bad)}")
            try:
                items.append(cls(**{key: _typed(names[key], value, at)
                                    for key, value in row.items()}))
            except TypeError as exc:
                raise CaseError(f"{at}: {exc}") from None
        parts[attr] = tuple(items)
    try:
        return Case(**head, **parts)
    except CaseError as exc:
        raise CaseError(f"{where}: {exc}") from None


def _typed(f: Any, value: Any, at: str) -> Any:
    kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise CaseError(f"{at}: {f.name} = {value!r} is not a number")
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseError(f"{at}: {f.name} = {value!r} is not an integer")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise CaseError(f"{at}: {f.name} = {value!r} is not true or false")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise CaseError(f"{at}: {f.name} = {value!r} is not a string")
        return value
    if f.name == "params":
        if not isinstance(value, dict) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value.values()):
            raise CaseError(f"{at}: params must map names to numbers")
        return {k: float(v) for k, v in value.items()}
    return value


def read_case(path: Path) -> Case:
    """The case file at ``path``, checked whole (CaseError naming what is wrong)."""
    return case_from_dict(read_document(Path(path), "case file", CaseError, "toml"),
                          str(path))



def scaled_case(case: Case, factor: float) -> Case:
    """``case`` at another operating point: every load's and generator's scheduled power
    times ``factor`` (the slack's set by the power flow)."""
    if not (factor > 0 and math.isfinite(factor)):
        raise ValueError(f"operating point scale must be positive, got {factor}")
    if factor == 1.0:
        return case
    return replace(
        case, loads=tuple(replace(ld, p_mw=ld.p_mw * factor, q_mvar=ld.q_mvar * factor)
                          for ld in case.loads),
        generators=tuple(replace(g, p_mw=g.p_mw * factor) for g in case.generators))


def shipped_cases() -> list[str]:
    """Names of the cases the package ships (``emulator/data/cases/NAME.toml``)."""
    folder = resources.files("emulator").joinpath("data/cases")
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir()
                  if p.name.endswith(".toml"))


def load_case(ref: str | Path) -> Case:
    """A shipped case by name, or a case file by path."""
    path = Path(ref)
    if path.suffix == ".toml" or path.exists():
        return read_case(path)
    if str(ref) not in shipped_cases():
        raise CaseError(f"no case {ref!r}: give a case file or one of "
                        f"{', '.join(shipped_cases())}")
    with resources.as_file(resources.files("emulator").joinpath(f"data/cases/{ref}.toml")) as p:
        return read_case(p)
