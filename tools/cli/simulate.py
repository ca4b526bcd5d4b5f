"""``upfc-hil simulate``: a batch run of a scenario, faster than real time."""

import argparse
import cmath
import json
from pathlib import Path

from bridge.settings import PLANT_WITH_ADDON
from bridge.wire import ADDON_VARIANTS
from tools.cli.arguments import (
    add_addon_arguments,
    add_ambient_arguments,
    add_law_arguments,
    add_link_arguments,
    add_plant_model_arguments,
    add_upfc_arguments,
    case_upfc,
    controller_setting,
    positive_float,
    refuse_upfc_flags,
    setting_and_law,
    writable_dir,
)

HELP = "batch run of a scenario (I-A ... IV-G, textbook, or a JSON file), faster than real time"
_SHOWN = ("completed", "p78_initial_mw", "p78_final_mw", "p78_swing_first_5s_mw",
          "p78_swing_last_5s_mw", "max_speed_deviation", "max_abs_delta_m_se", "alpha_range",
          "addon_mode", "addon_events")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", nargs="?",
                        help="I-A ... IV-G, textbook, or a scenario .json file (with --case: a "
                             "file whose events name the case's buses and branches)")
    parser.add_argument("--case", metavar="CASE",
                        help="a shipped case (upfc-hil case list) or a case file: its machines "
                             "and controls from the model library, with a UPFC if --upfc (or "
                             "the case file) puts one on a branch; writes run.csv and run.rrd "
                             "to --out (default kundur-upfc: the Kundur plant with its UPFC, "
                             "as without --case)")
    add_upfc_arguments(parser)
    parser.add_argument("--controller", type=controller_setting, default="pi",
                        metavar="none|pi|pi-soft|pi+st|pi+st-frozen|pi+st-fixed|pi+st-spec|"
                                "pi+LAW",
                        help="pi: the PI controls with Table IV's gains; pi-soft: with the "
                             "earlier gains; pi+st: the self-tuning add-on (its law "
                             "re-designed every sample); pi+st-frozen: the same add-on, its "
                             "model frozen between commissionings (the earlier pi+st); "
                             "pi+st-fixed: the first round's add-on; pi+st-spec: the paper's "
                             "as docs/CONTROLLER-SPEC.md specifies it; pi+LAW: pi with "
                             "--law LAW")
    parser.add_argument("--duration", type=positive_float,
                        help="seconds (default: the scenario's, 20)")
    parser.add_argument("--dt", type=positive_float, default=1e-3, help="step (0.001 s)")
    parser.add_argument("--out", type=Path, help="write run.csv and run.rrd here")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_addon_arguments(parser)
    add_law_arguments(parser)
    add_ambient_arguments(parser)
    add_link_arguments(parser)
    add_plant_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from emulator.case import KUNDUR_UPFC

    if args.case is not None and args.case != KUNDUR_UPFC:
        return _case_run(args)
    refuse_upfc_flags(args)
    if args.scenario is None:
        raise ValueError("simulate: give a scenario (or --case CASE)")
    from bridge.wire import LAYOUT_TWO_AREA
    from controller.addon import load_model, save_model
    from controller.laws import guarded, law_choice
    from controller.profiles import addon_overrides
    from emulator.scenarios import load_scenario, with_ambient
    from tools.drivers.batch import make_plant, simulate, write_outputs

    setting, law = setting_and_law(args.controller, args.law)
    chosen = law_choice(law, args.law_param, args.law_file)
    if chosen is not None and setting != "pi":
        raise ValueError("--law-file runs as the add-on of --controller pi")
    scenario = load_scenario(args.scenario)
    if args.ambient or args.ambient_seed is not None:
        scenario = with_ambient(scenario, args.ambient_seed)
    overrides = (addon_overrides(LAYOUT_TWO_AREA, setting, probe=args.probe)
                 if setting in ADDON_VARIANTS else None)
    plant = make_plant(scenario, PLANT_WITH_ADDON if chosen else setting, args.dt, args.loads,
                       args.saturation)
    result = simulate(scenario, setting, dt=args.dt, duration=args.duration,
                      plant=plant, st_params=overrides,
                      addon_model=None if args.model_in is None else load_model(args.model_in),
                      law=None if chosen is None else guarded(*chosen),
                      delay_s=args.delay, jitter_s=args.delay_jitter,
                      meas_delay_s=args.meas_delay, meas_jitter_s=args.meas_delay_jitter,
                      delay_seed=args.delay_seed, loss=args.loss, meas_loss=args.meas_loss)
    paths = write_outputs(result, writable_dir(args.out)) if args.out else {}
    if args.model_out:
        if result.model is None:
            raise ValueError(f"no self-tuning model in service at the end of the run to write "
                             f"to {args.model_out} (controller {args.controller})")
        paths["model"] = save_model(result.model, args.model_out, scenario=scenario.name,
                                    made_by="upfc-hil simulate --model-out")
    summary = {**result.summary, "outputs": {k: str(v) for k, v in paths.items()}}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0 if result.summary["completed"] else 1
    print(f"{scenario.name} with {args.controller}"
          f"{'' if chosen is None or args.law is None else ' + ' + chosen[0]}: "
          f"{summary['steps']} steps of "
          f"{args.dt * 1e3:g} ms in {summary['wall_s']:.3f} s "
          f"({summary['real_time_factor']:.0f}x real time)")
    for key in (k for k in _SHOWN if k in summary):
        value = summary[key]
        print(f"  {key:<26} {value:.4g}" if isinstance(value, float) else f"  {key:<26} {value}")
    if paths:
        print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if result.summary["completed"] else 1


def _fault_report(plant, scenario) -> list[dict]:
    """Each fault from its start: its Z2 and the Z0 it used, given on the event or assumed
    (the default zero-sequence network, ``GridPlant.sequence_impedances``; None where that
    has no path to ground); a three-phase fault uses neither."""
    out: list[dict] = []
    before: tuple = ()
    for t, faults, opened, steps in plant.topologies(scenario.events):
        for f in (f for f in faults if f not in before):
            row = {"bus": f.bus, "type": f.kind, "start_s": t,
                   "impedance_pu": [f.impedance.real, f.impedance.imag]}
            if f.kind != "3ph":
                z2, z0, given = plant.sequence_impedances(f, opened, steps)
                row |= {"z2_pu": [z2.real, z2.imag],
                        "z0_pu": None if cmath.isinf(z0) else [z0.real, z0.imag],
                        "z0": "given" if given else "assumed"}
            out.append(row)
        before = faults
    return out


def _case_loop_run(args: argparse.Namespace, case, upfc: str) -> int:
    """A batch closed loop of a case's UPFC under none, pi or pi+LAW, its declared signal's
    ringdown read by the matrix pencil (``tools.studies.grid_damping``)."""
    import numpy as np

    from bridge.documents import read_document
    from bridge.recording import save_columns
    from controller.laws import law_choice
    from emulator.case_plant import FLAT
    from emulator.scenarios import ScenarioError
    from tools.studies.grid_damping import CaseLoop, run_case_loop

    setting, law = setting_and_law(args.controller, args.law)
    chosen = law_choice(law, args.law_param, args.law_file)
    if chosen is not None:
        setting = f"pi+{chosen[0]}"
    scenario = {"name": FLAT} if args.scenario in (None, FLAT) else \
        read_document(Path(args.scenario), "scenario file", ScenarioError, "json")
    duration = args.duration or float(scenario.get("duration_s", 20.0))
    spec = CaseLoop(args.case, upfc, scenario, setting, args.signal, duration_s=duration,
                    dt=args.dt, delay_s=args.delay, meas_delay_s=args.meas_delay,
                    law_params=tuple(sorted((chosen or ("", {}))[1].items())))
    result = run_case_loop(spec)
    summary = {"case": case.name, "upfc": upfc, "signal": result.names[-4],
               "controller": setting, "scenario": scenario.get("name", "scenario"),
               "steps": int(result.t.size), "wall_s": result.wall_s,
               "ringdown": result.ringdown, "outputs": {}}
    if args.out:
        out = writable_dir(args.out)
        csv = out / "run.csv"
        np.savetxt(csv, np.column_stack([result.t, result.data]), delimiter=",",
                   fmt="%.10g", header=",".join(["t_s", *result.names]), comments="")
        n = sum(name.startswith("omega_") for name in result.names)
        rrd = save_columns(out / "run.rrd", f"{case.name}-{summary['scenario']}", result.t,
                           {"case/omega": result.data[:, 1:n + 1],
                            "case/upfc": result.data[:, -3:]},
                           {"case/omega": [x[len("omega_"):] for x in result.names[1:n + 1]],
                            "case/upfc": list(result.names[-3:])})
        summary["outputs"] = {"csv": str(csv), "rrd": str(rrd)}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        ring = result.ringdown
        mode = (f"{ring['freq_hz']:.3f} Hz at {100 * ring['damping_ratio']:.2f} % damping"
                if "freq_hz" in ring else ring["error"])
        print(f"{case.name}, UPFC on {upfc} under {setting}, {summary['scenario']}: "
              f"{summary['steps']} steps in {result.wall_s:.2f} s; {summary['signal']}'s "
              f"ringdown from {ring['window_s'][0]:.2f} s: {mode}")
        if summary["outputs"]:
            print("wrote " + ", ".join(summary["outputs"].values()))
    return 0


def _case_run(args: argparse.Namespace) -> int:
    """A batch run of a case under a scenario of its own names (no UPFC, no controller)."""
    import time

    import numpy as np

    from bridge.recording import save_columns
    from emulator.case import load_case
    from emulator.case_plant import load_case_scenario
    from emulator.grid import GridPlant

    case = load_case(args.case)
    upfc = case_upfc(args, case)
    if upfc:
        return _case_loop_run(args, case, upfc)
    if args.controller != "pi" or args.law is not None or args.law_file is not None:
        raise ValueError("simulate --case: without a UPFC (--upfc BRANCH) a case has no "
                         "damping controller; leave --controller and --law out")
    scenario = load_case_scenario(args.scenario, case)
    plant = GridPlant.from_case(case)
    duration = args.duration or scenario.duration_s
    start = time.perf_counter()
    t, omega = plant.simulate(duration, args.dt, plant.topologies(scenario.events))
    wall = time.perf_counter() - start
    completed = bool(np.all(np.isfinite(omega)))
    summary: dict = {"case": case.name, "scenario": scenario.name, "machines": len(plant.units),
               "states": int(plant.x0.size), "steps": int(t.size - 1), "wall_s": wall,
               "real_time_factor": duration / wall, "completed": completed,
               "max_speed_deviation": float(np.nanmax(np.abs(omega - 1.0))),
               "faults": _fault_report(plant, scenario), "outputs": {}}
    if args.out:
        out = writable_dir(args.out)
        csv = out / "run.csv"
        np.savetxt(csv, np.column_stack([t, omega]), delimiter=",", fmt="%.10g",
                   header=",".join(["t_s", *(f"omega_{u}" for u in plant.units)]),
                   comments="")
        rrd = save_columns(out / "run.rrd", f"{case.name}-{scenario.name}", t,
                           {"case/omega": omega}, {"case/omega": plant.units})
        summary["outputs"] = {"csv": str(csv), "rrd": str(rrd)}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{case.name} / {scenario.name}: {len(plant.units)} machines, {summary['steps']} "
              f"steps of {args.dt * 1e3:g} ms in {wall:.3f} s ({summary['real_time_factor']:.0f}x "
              f"real time); largest speed deviation {summary['max_speed_deviation']:.4g} pu")
        for f in summary["faults"]:
            line = f"  {f['type']} fault at bus {f['bus']} from {f['start_s']:g} s"
            if "z2_pu" in f:
                z0 = "inf" if f["z0_pu"] is None else "{:.4g}{:+.4g}j".format(*f["z0_pu"])
                line += (": Z2 = {:.4g}{:+.4g}j pu, ".format(*f["z2_pu"])
                         + f"Z0 = {z0} pu ({f['z0']})")
            print(line)
        if summary["outputs"]:
            print("wrote " + ", ".join(summary["outputs"].values()))
    return 0 if completed else 1
