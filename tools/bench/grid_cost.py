"""What every shipped case's plant costs as the grid grows (JSON for ``upfc-hil bench --grid``).

Per case that ``emulator.grid`` can build (the others are listed with the reason it gave):

- the step: one ``rk4_step`` at dt = 1 ms on the intact network, warm JIT, garbage collector
  off (``tools.bench.suite``'s helpers);
- a 20 s batch run (``GridPlant.simulate``) with a bolted three-phase fault, best of
  ``batch_repeats`` after a warm-up run (the topologies' impedance matrices are cached by then);
  the fault bus and times from ``tools.cases.andes_dynamics.FAULTS`` when it has the case,
  otherwise the case's first load bus from 1.0 s to 1.083 s (the JSON says which);
- ANDES's TDS of the same case and fault on the same machine in the same run, at ANDES's
  default step, and the ratio ANDES / ours against the issue's 30x;
- the plant kernel alone paced at 1 ms against wall-clock deadlines in a child process
  (SCHED_FIFO 80, pinned, as ``tools.bench.floor``'s loop, falling back to what is allowed),
  with the emulator's overrun policy (``emulator.process.Overruns``), beside the platform floor
  measured right after for as long: the kernel's own share of a real-time step, no frames,
  controller or telemetry in the loop. Where a case cannot keep 1 ms, the smallest of
  ``CANDIDATE_STEPS_S`` its step fits with margin is named, with a short run at that step to
  show RK4 stays stable there;
- the real-time pair itself (``upfc-hil run --case CASE``: the emulator process on the case
  over Zenoh, the controller process running the POD law, recordings and stats, the same
  fault as a scenario file; SCHED_FIFO 80, pinned, mlocked), with the emulator's overruns and
  the controller's misses per minute, the run's verdict and whether its recordings verify,
  beside a floor measured right after it for as long.

The child: ``python -m tools.bench.grid_cost CASE PRIORITY CPU PERIOD_S STEPS BUS T_ON T_OFF``
(JSON on stdout).
"""

import gc
import json
import math
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from typing import Any

import numpy as np

from bridge.floor import FLOOR_LATE_KEY, FLOOR_LATE_US
from emulator.case import KUNDUR_UPFC, CaseError, load_case, shipped_cases
from emulator.grid import GridPlant, rk4_step
from emulator.network import NetworkDataError
from emulator.power_flow import PowerFlowError
from tools.bench.floor import RT_PRIORITY, platform_floor
from tools.bench.suite import collector_off, percentiles, time_calls
from tools.cases.andes_dynamics import FAULTS, FIVE_CYCLES, INSTALL_HINT, andes_system, case_file

DT_S = 1e-3
BATCH_S = 20.0
DEFAULT_FAULT = {key: FIVE_CYCLES[key] for key in ("t_on", "t_off")}
"""The fault's times where ``andes_dynamics.FAULTS`` has no entry for a case (5 cycles)."""
TARGET_RATIO = 30.0
"""The issue's target: ANDES's TDS at least this many times our batch run, on every case."""
CANDIDATE_STEPS_S = (1e-3, 2e-3, 5e-3, 10e-3)
STEP_MARGIN = 0.5
"""A coarser step fits with margin when the step's p99 is within this share of it (no paced
run proves a coarser step, so it keeps half the period for the wake-up and the I/O)."""
STABLE_CHECK_S = 2.0
MAX_CATCHUP = 5
"""The emulator's default catch-up for a plant that does not wait for its answers."""
WHAT = ("realtime: emulator.grid.rk4_step alone, paced on a PacingClock at period_s in a child "
        "process (SCHED_FIFO and pinning as asked, the rest as realtime_warnings say), the "
        "same fault as the batch run, the emulator's overrun policy (catch up to 5 steps, then "
        "re-anchor). An overrun is a step that ends after the next deadline; a late wake-up is "
        "one more than the floor's threshold late. It is the plant kernel paced alone, not the "
        "Zenoh emulator process (that is the pair row): no frames, no controller, no "
        "telemetry. floor: the bare 1 ms loop (tools.bench.floor) on the same CPU for as "
        "long, right after. keeps_1ms: step p99 (bench and paced) within 1 ms and overruns "
        "per minute within bridge.summary's allowance on the floor (FLOOR_FACTOR x the "
        "floor's late wake-ups per minute + STALL_ALLOWANCE in the run). pair: upfc-hil run "
        "--case CASE --controller pi+pod for as long, SCHED_FIFO 80, pinned, mlocked; "
        "pair_floor: the bare loop right after it; pair_within_floor: its emulator overruns "
        "per minute within that allowance on pair_floor.")


def fault_of(name: str, plant: GridPlant) -> dict:
    """The case's benchmark fault: bus, t_on, t_off and where they come from."""
    entry = FAULTS.get(name)
    if isinstance(entry, dict) and {"bus", "t_on", "t_off"} <= set(entry):
        return {"bus": int(entry["bus"]), "t_on": float(entry["t_on"]),
                "t_off": float(entry["t_off"]),
                "source": "tools.cases.andes_dynamics.FAULTS"}
    loaded = {load.bus for load in plant.case.loads if load.in_service}
    bus = next(b.number for b in plant.case.buses if b.number in loaded)
    return {"bus": bus, **DEFAULT_FAULT,
            "source": "the case's first load bus (tools.cases.andes_dynamics.FAULTS has no "
                      "entry for it)"}


def _events(fault: dict) -> tuple[tuple[float, int | None, tuple[str, ...]], ...]:
    return ((fault["t_on"], fault["bus"], ()), (fault["t_off"], None, ()))


def step_cost(plant: GridPlant, calls: int) -> dict:
    """One rk4_step's wall time at dt = 1 ms on the intact network (warm, GC off)."""
    x = plant.x0.copy()
    z = plant.z_matrix()
    work, cwork, alg = plant.workspace()
    tables = plant.tables
    rk4_step(x, DT_S, tables, z, 0.0, work, cwork, alg)  # compile or load the kernel
    with collector_off():
        ns = time_calls(lambda _k: rk4_step(x, DT_S, tables, z, 0.0, work, cwork, alg), calls)
    return percentiles(ns)


def batch_run(plant: GridPlant, fault: dict, repeats: int) -> dict:
    """The 20 s faulted batch run's wall time: best of ``repeats`` after a warm-up."""
    events = _events(fault)
    _, omega = plant.simulate(BATCH_S, DT_S, events)
    walls = []
    with collector_off():
        for _ in range(repeats):
            started = time.perf_counter()
            _, omega = plant.simulate(BATCH_S, DT_S, events)
            walls.append(time.perf_counter() - started)
    return {"best_s": min(walls), "all_s": walls, "omega_finite": bool(np.isfinite(omega).all()),
            "omega_range_pu": [float(omega.min()), float(omega.max())]}


def _andes_system(name: str, fault: dict) -> Any:
    """The case in ANDES with the fault (``andes_dynamics.andes_system``), its power flow
    run."""
    entry = FAULTS[name]
    folder = entry.get("folder", "andes")
    ss = andes_system(case_file(entry["raw"], folder), case_file(entry["dyr"], folder), fault)
    ss.PFlow.run()
    if not ss.PFlow.converged:
        raise RuntimeError("ANDES's power flow did not converge")
    ss.TDS.config.no_tqdm = 1
    return ss


def andes_tds(name: str, fault: dict) -> dict:
    """ANDES's TDS.run wall time for 20 s of the case with the fault, at ANDES's default step,
    after an untimed short run (ANDES's code generation and imports); ``tds_s`` None and a
    reason where it cannot run."""
    out: dict[str, Any] = {"tds_s": None, "step_s": None, "reason": None}
    try:
        out["version"] = metadata.version("andes")
    except metadata.PackageNotFoundError:
        return out | {"reason": f"andes is not installed: {INSTALL_HINT}"}
    if name not in FAULTS:
        return out | {"reason": f"no RAW+DYR pair for {name} in tools.cases.andes_dynamics"}
    try:
        warm = _andes_system(name, fault)
        warm.TDS.config.tf = fault["t_off"] + 0.2
        warm.TDS.run()
        del warm
        gc.collect()
        started = time.perf_counter()
        ss = _andes_system(name, fault)
        setup = time.perf_counter() - started
        ss.TDS.config.tf = BATCH_S
        gc.collect()
        started = time.perf_counter()
        ss.TDS.run()
        wall = time.perf_counter() - started
    except Exception as exc:  # ANDES fails in its own ways; the bench goes on without it
        return out | {"reason": f"ANDES failed on {name}: {type(exc).__name__}: {exc}"}
    t = np.asarray(ss.dae.ts.t, dtype=float)
    return out | {"tds_s": wall, "step_s": float(ss.TDS.config.tstep), "setup_s": setup,
                  "steps": int(t.size - 1), "completed": bool(abs(t[-1] - BATCH_S) < 1e-6),
                  "machines": int(sum(m.n for m in ss.SynGen.models.values())),
                  "files": [FAULTS[name]["raw"], FAULTS[name]["dyr"]]}


def paced_run(name: str, fault: dict, seconds: float, cpu: int,
              period_s: float = DT_S) -> dict:
    """The plant kernel paced at ``period_s`` for ``seconds`` in a child process (SCHED_FIFO
    80, pinned to ``cpu`` where allowed): overruns, late wake-ups, step times."""
    steps = max(1, round(seconds / period_s))
    done = subprocess.run(
        [sys.executable, "-m", "tools.bench.grid_cost", name, str(RT_PRIORITY), str(cpu),
         repr(period_s), str(steps), str(fault["bus"]), repr(fault["t_on"]),
         repr(fault["t_off"])],
        capture_output=True, text=True, check=True, timeout=seconds * 3 + 120)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    late_us = np.array(found["late_ns"]) / 1e3
    minutes = steps * period_s / 60.0
    late = int((late_us > FLOOR_LATE_US).sum())
    return {"period_s": period_s, "seconds": steps * period_s, "steps": steps,
            "wall_s": found["wall_s"], "priority": RT_PRIORITY, "cpu": cpu,
            "sched_fifo": found["sched_fifo"], "affinity": found["affinity"],
            "realtime_warnings": found["warnings"],
            "step_us": percentiles(np.array(found["step_ns"])),
            "wake_late_us": {"p50_us": float(np.percentile(late_us, 50)),
                             "p99_us": float(np.percentile(late_us, 99)),
                             "p99.9_us": float(np.percentile(late_us, 99.9)),
                             "max_us": float(late_us.max())},
            FLOOR_LATE_KEY: late, "late_wakeups_per_minute": late / minutes,
            "overruns": found["overruns"], "overruns_per_minute": found["overruns"] / minutes,
            "reanchors": found["reanchors"], "steps_skipped": found["skipped"],
            "omega_finite": found["omega_finite"], "what": WHAT}


def pair_run(name: str, fault: dict, seconds: float) -> dict:
    """``upfc-hil run --case name`` for ``seconds`` in real time (the POD law in the controller
    process, the fault as a scenario file): the emulator's overruns, the controller's misses,
    the verdict, the recordings."""
    import tempfile
    from pathlib import Path

    from bridge.run_folder import load_run_summary, load_stats
    from emulator.scenarios import CYCLE_S
    from tools.recordings.repair import verifies

    with tempfile.TemporaryDirectory(prefix=f"grid-pair-{name}-") as tmp:
        folder = Path(tmp)
        scenario = folder / "fault.json"
        scenario.write_text(json.dumps({
            "name": f"{name}-bus{fault['bus']}", "duration_s": max(seconds, BATCH_S),
            "events": [{"kind": "fault", "type": "3ph", "bus": fault["bus"],
                        "start_s": fault["t_on"],
                        "cycles": (fault["t_off"] - fault["t_on"]) / CYCLE_S}]}))
        done = subprocess.run(
            [sys.executable, "-m", "tools.cli", "run", "--case", name, "--controller", "pi+pod",
             "--scenario", str(scenario), "--duration", repr(seconds), "--out",
             str(folder / "run"), "--rt-priority", str(RT_PRIORITY), "--pin", "--mlock",
             "--floor-seconds", "0"],
            capture_output=True, text=True, timeout=seconds * 3 + 180)
        stats = load_stats(folder / "run")
        summary = load_run_summary(folder / "run") or {}
        emulator, controller = stats.get("emulator", {}), stats.get("controller", {})
        if not emulator or not controller:
            return {"error": f"the run left no stats (exit {done.returncode})",
                    "stderr": done.stderr.strip().splitlines()[-3:]}
        minutes = emulator["steps"] * emulator["dt_s"] / 60.0
        verdict = summary.get("verdict", {})
        return {"seconds": emulator["steps"] * emulator["dt_s"], "exit_code": done.returncode,
                "overruns": emulator["deadline"]["misses"],
                "overruns_per_minute": emulator["deadline"]["misses"] / minutes,
                "reanchors": emulator["overrun_policy"]["reanchors"],
                "steps_skipped": emulator["overrun_policy"]["steps_skipped"],
                "compute_us": {k: emulator["timing"]["compute"][k]
                               for k in ("p50_us", "p99_us", "p99.9_us", "max_us")},
                "controller_misses": controller["deadline"]["misses"],
                "controller_misses_per_minute": controller["deadline"]["misses"] / minutes,
                "controller_cycles": controller["deadline"]["cycles"],
                "verdict": verdict.get("line"), "healthy": verdict.get("healthy"),
                "recordings_verify": all(verifies(folder / "run" / f"{role}.rrd")
                                         for role in ("emulator", "controller")),
                "realtime_warnings": emulator.get("realtime_warnings")}


def _floor(seconds: float, cpu: int) -> dict:
    floor = platform_floor(seconds, cpu)
    return floor | {"late_wakeups_per_minute": floor[FLOOR_LATE_KEY] * 60.0 / floor["seconds"]}


def keeps_1ms(step_p99_us: float, realtime: dict | None, floor: dict | None) -> dict:
    """Whether the case keeps 1 ms: its step p99 within the period and, where it was paced,
    its overruns within what the run verdicts allow on this machine's floor."""
    out: dict[str, Any] = {"step_p99_within_1ms": step_p99_us <= DT_S * 1e6}
    if realtime is None or floor is None or "error" in realtime or "error" in floor:
        out["overruns_within_floor"] = None
        out["keeps"] = out["step_p99_within_1ms"] and step_p99_us <= STEP_MARGIN * DT_S * 1e6
        return out
    allowed = allowed_per_minute(floor, realtime["seconds"])
    out["overruns_allowed_per_minute"] = allowed
    out["overruns_within_floor"] = realtime["overruns_per_minute"] <= allowed
    out["keeps"] = bool(out["step_p99_within_1ms"] and out["overruns_within_floor"]
                        and realtime["step_us"]["p99_us"] <= DT_S * 1e6)
    return out


def kept_step(step_p99_us: float, keeps_first: bool) -> float | None:
    """The smallest of ``CANDIDATE_STEPS_S`` the case keeps: 1 ms when it was shown to, else
    the first coarser one whose p99 step fits with ``STEP_MARGIN``; None when none does."""
    if keeps_first:
        return CANDIDATE_STEPS_S[0]
    for dt in CANDIDATE_STEPS_S[1:]:
        if step_p99_us <= STEP_MARGIN * dt * 1e6:
            return dt
    return None


def stable_at(plant: GridPlant, dt: float, fault: dict) -> dict:
    """A short faulted run at ``dt``: RK4 is still stable there when omega stays finite."""
    _, omega = plant.simulate(STABLE_CHECK_S, dt, _events(fault))
    finite = bool(np.isfinite(omega).all())
    return {"dt_s": dt, "seconds": STABLE_CHECK_S, "omega_finite": finite,
            "omega_max_dev_pu": float(np.abs(omega - 1.0).max()) if finite else None}


def _case_row(name: str, plant: GridPlant, step_calls: int, batch_repeats: int,
              realtime_s: float, cpu: int, andes: bool) -> dict:
    fault = fault_of(name, plant)
    step = step_cost(plant, step_calls)
    batch = batch_run(plant, fault, batch_repeats)
    if andes:
        tds = andes_tds(name, fault)
    else:
        tds = {"tds_s": None, "step_s": None, "reason": "not asked for (andes=False)"}
    ratio = tds["tds_s"] / batch["best_s"] if tds["tds_s"] is not None else None
    realtime: dict | None = None
    floor: dict | None = None
    if realtime_s > 0:
        try:
            realtime = paced_run(name, fault, realtime_s, cpu)
        except (OSError, ValueError, subprocess.SubprocessError) as exc:
            said = getattr(exc, "stderr", None) or ""
            if isinstance(said, bytes):  # a TimeoutExpired's output stays bytes
                said = said.decode(errors="replace")
            realtime = {"error": f"the paced run failed: {exc}",
                        "stderr": said.strip().splitlines()[-3:]}
        try:
            floor = _floor(realtime_s, cpu)
        except (OSError, ValueError, subprocess.SubprocessError) as exc:
            floor = {"error": f"the floor could not be measured: {exc}"}
    pair: dict | None = None
    pair_floor: dict | None = None
    if realtime_s > 0:
        try:
            pair = pair_run(name, fault, realtime_s)
        except (OSError, ValueError, subprocess.SubprocessError) as exc:
            pair = {"error": f"the real-time pair failed: {exc}"}
        try:
            pair_floor = _floor(realtime_s, cpu)
        except (OSError, ValueError, subprocess.SubprocessError) as exc:
            pair_floor = {"error": f"the floor could not be measured: {exc}"}
    worst_p99 = step["p99_us"]
    if realtime is not None and "step_us" in realtime:
        worst_p99 = max(worst_p99, realtime["step_us"]["p99_us"])
    judged = keeps_1ms(worst_p99, realtime, floor)
    kept = kept_step(worst_p99, judged["keeps"])
    judged["kept_step_s"] = kept
    judged["step_p99_us"] = worst_p99
    if kept is not None and kept > DT_S:
        judged["stability_at_kept_step"] = stable_at(plant, kept, fault)
    return {"case": name, "machines": len(plant.units), "buses": len(plant.case.buses),
            "states": int(plant.x0.size), "gen_buses": int(plant.gen_bus_rows.size),
            "fault": fault, "step_us": step, "batch_20s_s": batch["best_s"], "batch": batch,
            "andes_tds_s": tds["tds_s"], "andes_step_s": tds["step_s"], "andes": tds,
            "ratio": ratio, "meets_30x": None if ratio is None else ratio >= TARGET_RATIO,
            "realtime": realtime, "floor": floor, "keeps_1ms": judged,
            "pair": pair, "pair_floor": pair_floor,
            "pair_within_floor": _pair_within(pair, pair_floor)}


def _pair_within(pair: dict | None, floor: dict | None) -> bool | None:
    """The pair's overruns within what the run verdicts allow on the floor measured after it
    (None: not run, or no floor)."""
    if pair is None or floor is None or "error" in pair or "error" in floor:
        return None
    allowed = pair["overruns_allowed_per_minute"] = allowed_per_minute(floor, pair["seconds"])
    return pair["overruns_per_minute"] <= allowed


def allowed_per_minute(floor: dict, seconds: float) -> float:
    """The overruns per minute a run of ``seconds`` may have on ``floor`` (the run verdict's
    allowance: ``bridge.summary``)."""
    from bridge.summary import FLOOR_FACTOR, STALL_ALLOWANCE

    return FLOOR_FACTOR * floor["late_wakeups_per_minute"] + STALL_ALLOWANCE / (seconds / 60.0)


def _machine() -> dict:
    import numba

    out = {"cpus": os.cpu_count(), "python": platform.python_version(),
           "processor": platform.machine(), "numba": numba.__version__,
           "numpy": np.__version__, "load_average_1min": os.getloadavg()[0]}
    try:
        out["andes"] = metadata.version("andes")
    except metadata.PackageNotFoundError:
        out["andes"] = None
    return out


def grid_bench(realtime_s: float = 60.0, cases: list[str] | None = None,
               step_calls: int = 5000, batch_repeats: int = 3, cpu: int = 0,
               andes: bool = True) -> dict:
    """The cost table as the work grows: every case (``cases``, default all shipped) that
    builds gets a row, the others are listed in ``skipped`` with the builder's reason."""
    rows: list[dict] = []
    skipped: list[dict] = []
    if cases is None:
        cases = [name for name in shipped_cases() if name != KUNDUR_UPFC]
        skipped.append({"case": KUNDUR_UPFC, "reason": "the bench's own plant with its UPFC: "
                        "its cost is the suite's (--hil, --study), not the grid's"})
    for name in cases:
        try:
            plant = GridPlant.from_case(load_case(name))
        except (CaseError, NetworkDataError, PowerFlowError) as exc:
            skipped.append({"case": name, "reason": f"{type(exc).__name__}: {exc}"})
            continue
        rows.append(_case_row(name, plant, step_calls, batch_repeats, realtime_s, cpu, andes))
    ratios = [r["ratio"] for r in rows]
    return {"cases": rows, "skipped": skipped, "machine": _machine(),
            "dt_s": DT_S, "batch_s": BATCH_S, "target_ratio": TARGET_RATIO,
            "meets_30x_on_every_case": (all(r >= TARGET_RATIO for r in ratios)
                                        if rows and None not in ratios else None),
            "realtime_s": realtime_s}


def _child(name: str, priority: int, cpu: int, period_s: float, steps: int,
           fault: dict) -> dict:
    """The paced loop (in the child): build and warm the plant, then real-time settings, then
    ``steps`` steps against the clock."""
    from bridge.clock import PacingClock, prepare_loop, realtime_setup
    from emulator.process import Overruns

    plant = GridPlant.from_case(load_case(name))
    tables = plant.tables
    switches = [(round(when / period_s), plant.z_matrix(bus, opened))
                for when, bus, opened in _events(fault)]
    x = plant.x0.copy()
    work, cwork, alg = plant.workspace()
    z = plant.z_matrix()
    warm = x.copy()
    for _ in range(10):
        rk4_step(warm, period_s, tables, z, 0.0, work, cwork, alg)
    late = np.zeros(steps, dtype=np.int64)
    spent = np.zeros(steps, dtype=np.int64)
    overruns = Overruns(MAX_CATCHUP, period_s)
    count = 0
    warnings = realtime_setup(priority, cpu, False)
    prepare_loop()
    gc.disable()
    clock = PacingClock(period_s)
    now = time.monotonic_ns
    nxt = 0
    started = now()
    clock.start(started)
    for k in range(steps):
        late[k] = clock.wait()
        while nxt < len(switches) and k >= switches[nxt][0]:
            z = switches[nxt][1]
            nxt += 1
        began = now()
        rk4_step(x, period_s, tables, z, 0.0, work, cwork, alg)
        done = now()
        spent[k] = done - began
        deadline = clock.deadline_ns(clock.k + 1)
        if done > deadline:
            count += 1
            skip = overruns.skip(done, deadline)
            if skip:
                clock.reanchor(skip)
    wall = (now() - started) / 1e9
    gc.enable()
    return {"warnings": warnings, "late_ns": late.tolist(), "step_ns": spent.tolist(),
            "overruns": count, "reanchors": overruns.reanchors, "skipped": overruns.skipped,
            "omega_finite": bool(np.isfinite(x[plant.omega_rows]).all()), "wall_s": wall,
            "sched_fifo": os.sched_getscheduler(0) == os.SCHED_FIFO,
            "affinity": sorted(os.sched_getaffinity(0))}


def main(argv: list[str]) -> None:
    name, priority, cpu = argv[0], int(argv[1]), int(argv[2])
    period_s, steps = float(argv[3]), int(argv[4])
    fault = {"bus": int(argv[5]), "t_on": float(argv[6]), "t_off": float(argv[7])}
    if not (math.isfinite(period_s) and period_s > 0 and steps > 0):
        raise SystemExit(f"period_s and steps must be positive, got {period_s}, {steps}")
    print(json.dumps(_child(name, priority, cpu, period_s, steps, fault)))


if __name__ == "__main__":
    main(sys.argv[1:])
