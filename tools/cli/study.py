"""``upfc-hil study``: the studies over batch runs, one subcommand each."""

import argparse
import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

from emulator.case import KUNDUR_UPFC
from emulator.scenarios import TABLE_I
from tools.cli.arguments import (
    add_upfc_arguments,
    case_upfc,
    json_object,
    positive_float,
    positive_int,
    refuse_upfc_flags,
    writable_dir,
)

if TYPE_CHECKING:
    from tools.studies.engine import EngineSpec

HELP = "the paper's studies over batch runs"


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """Where a study's batch runs run (tools.studies.engine)."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int,
                       help="worker processes of the embedded Dask cluster (default: cores)")
    where.add_argument("--scheduler", metavar="tcp://HOST:8786",
                       help="run on an existing Dask cluster instead (its workers need this "
                            "package's version installed; docs/GUIDE.md: Studies on a cluster); "
                            "tls://HOST:8786 with --scheduler-tls, IPv6 as tcp://[::1]:8786")
    parser.add_argument("--scheduler-tls", type=Path, metavar="DIR",
                        help="the tls:// scheduler's CA and this client's certificate and key: "
                             "DIR/ca.pem, DIR/dask.pem, DIR/dask.key (upfc-hil keys --out KEYS "
                             "makes them in KEYS/dask)")


def engine_of(args: argparse.Namespace) -> "EngineSpec":
    """The one engine of a study's command line (its --workers or --scheduler, its
    certificates, and --quiet)."""
    from tools.studies.engine import EngineSpec, dask_tls_files

    tls = dask_tls_files(args.scheduler_tls) if args.scheduler_tls else None
    return EngineSpec(args.workers, args.scheduler, tls, progress=not args.quiet)


def _add_sweep(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--spec", type=Path, required=True, metavar="FILE.toml",
                        help="axes, sampling and figures (docs/GUIDE.md: Sweeps)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="results folder; a second call resumes the points not done")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the point count and an estimated time, run nothing")
    add_engine_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _run_sweep(args: argparse.Namespace) -> int:
    from tools.studies.sweep import estimate, format_estimate, run_sweep, summary_text
    from tools.studies.sweep_spec import load_spec

    spec = load_spec(args.spec)
    out = writable_dir(args.out)
    if args.dry_run:
        print(format_estimate(estimate(spec, out, args.workers)))
        return 0
    result = run_sweep(spec, out, engine_of(args))
    print(summary_text(result, spec))
    failed = sum(r["status"] != "ok" for r in result.rows)
    print(f"{len(result.rows)} points ({result.ran} run now, {failed} failed, reasons in the "
          f"table) in {result.wall_s:.0f} s; wrote {result.paths['parquet']}, "
          f"{result.paths['csv'].name}, {len(result.paths) - 3} figures in {out / 'figures'}")
    if result.interrupted:
        print("interrupted: the finished points are kept; run the same command to resume")
        return 130
    return 0


def _add_table_i_runs(parser: argparse.ArgumentParser, out: str) -> None:
    """The flags of a study over Table I's runs: its folder, which runs, how long."""
    parser.add_argument("--out", type=Path, default=Path(out), help="output folder")
    parser.add_argument("--runs", default=",".join(TABLE_I),
                        help=f"comma-separated runs (default: {','.join(TABLE_I)})")
    parser.add_argument("--duration", type=positive_float, default=20.0, help="seconds (20)")


def _add_table2(parser: argparse.ArgumentParser) -> None:
    _add_table_i_runs(parser, "runs/table2")
    parser.add_argument("--dt", type=positive_float, default=1e-3, help="plant step (0.001 s)")
    parser.add_argument("--tuned-gains", type=Path, metavar="FILE",
                        help="tune-pi.json: adds a pi-tuned column")
    parser.add_argument("--st-params", type=json_object, metavar="JSON",
                        help="self-tuning controller overrides, e.g. '{\"alpha_min\": 0.8}'")
    add_engine_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _run_table2(args: argparse.Namespace) -> int:
    from controller.addon import addon_config
    from tools.studies.table2 import table2
    from tools.studies.tune_pi import load_tuned_gains

    tuned = load_tuned_gains(args.tuned_gains) if args.tuned_gains else None
    addon_config(args.st_params or {})  # a bad override fails before any worker starts
    out = writable_dir(args.out)
    result = table2(out, scenarios=args.runs.split(","), duration_s=args.duration, dt=args.dt,
                    tuned_gains=tuned, st_params=args.st_params, engine=engine_of(args))
    print((out / "table2.md").read_text(), end="")
    print(f"wrote {out / 'table2.md'}, table2.csv, table2.json, "
          f"{len(result.figures)} figures in {out / 'figures'}, runs in {out / 'runs'} "
          f"({result.meta['wall_s']:.0f} s)")
    return 0


def _add_tune_pi(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--condition", default="II", help="I, II, III or IV (II)")
    parser.add_argument("--gains", default="kp_p,ki_p,kp_q,ki_q",
                        help="which series PI gains to tune (default: all four)")
    parser.add_argument("--duration", type=positive_float, default=15.0,
                        help="seconds per run")
    parser.add_argument("--dt", type=positive_float, default=1e-3)
    parser.add_argument("--max-evals", type=positive_int, default=80,
                        help="objective evaluations (each one batch run per disturbance)")
    parser.add_argument("--out", type=Path, default=Path("runs/tune-pi"), help="output folder")
    add_engine_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no line per evaluation")


def _run_tune_pi(args: argparse.Namespace) -> int:
    from tools.studies.tune_pi import tune_pi

    out = writable_dir(args.out)

    def progress(n: int, value: float, gains: dict) -> None:
        if not args.quiet:
            print(f"  evaluation {n:3d}: objective {value:.5f}  "
                  + "  ".join(f"{k}={v:.4g}" for k, v in gains.items()), flush=True)

    result = tune_pi(args.condition, args.gains.split(","), args.duration, args.dt,
                     args.max_evals, progress, engine=engine_of(args))
    path = out / "tune-pi.json"
    fields = dataclasses.asdict(result)
    path.write_text(json.dumps(fields, indent=2) + "\n")
    print(json.dumps({k: fields[k] for k in ("initial_gains", "initial_objective",
                                              "tuned_gains", "tuned_objective", "evaluations",
                                              "wall_s")}, indent=2))
    print(f"wrote {path} (use: upfc-hil study table2 --tuned-gains {path})")
    return 0


def _add_tune_pod(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--condition", default="II", help="I, II, III or IV (II; the Kundur "
                        "plant's)")
    parser.add_argument("--case", metavar="CASE",
                        help="tune on a case instead (with --upfc BRANCH, or the case file's "
                             "upfc_branch): a shipped case or a case file")
    add_upfc_arguments(parser)
    parser.add_argument("--mode", default="least-damped", metavar="least-damped|HZ",
                        help="with --case: the mode to damp, the least damped inter-area mode "
                             "(below 1 Hz) or the electromechanical mode nearest HZ")
    parser.add_argument("--target", type=positive_float, default=0.15,
                        help="inter-area damping ratio to reach by the eigenvalues (0.15)")
    parser.add_argument("--washout", type=positive_float, default=10.0,
                        help="washout time constant, s (10)")
    parser.add_argument("--out", type=Path, default=Path("runs/tune-pod"),
                        help="output folder: pod.json (use: --law pod --law-param "
                             "file=\"DIR/pod.json\")")


def _run_tune_pod(args: argparse.Namespace) -> int:
    from controller.pod import save_params
    from tools.studies.tune_pod import tune_pod

    out = writable_dir(args.out)
    if args.case is not None and args.case != KUNDUR_UPFC:
        from emulator.case import load_case
        from tools.studies.tune_pod import tune_pod_on_case

        upfc = case_upfc(args, load_case(args.case))
        result = tune_pod_on_case(args.case, upfc, args.signal, args.mode, args.target,
                                  t_w=args.washout)
    else:
        refuse_upfc_flags(args)
        result = tune_pod(args.condition, args.target, t_w=args.washout)
    fields = dataclasses.asdict(result)
    path = save_params(result.params, out / "pod.json", made_by="upfc-hil study tune-pod",
                       **{k: v for k, v in fields.items() if k != "params"})
    print(json.dumps({k: fields[k] for k in ("params", "open_loop", "residue",
                                              "compensation_deg", "closed_loop",
                                              "target_met")}, indent=2))
    print(f"wrote {path} (use: --law pod --law-param file=\"{path}\")")
    return 0 if result.target_met else 1


def _add_delay(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="I-A")
    parser.add_argument("--case", metavar="CASE",
                        help="the wide-area loop on a case instead (with --upfc, --signal and "
                             "--pod): its delay margin by the eigenvalues, checked by batch "
                             "runs at --check delays")
    add_upfc_arguments(parser)
    parser.add_argument("--pod", type=Path, metavar="FILE",
                        help="with --case: the POD's parameters (study tune-pod --case's "
                             "pod.json)")
    parser.add_argument("--check", type=float, nargs="*", default=[0.05, 0.15], metavar="S",
                        help="with --case: delays checked by batch runs (0.05 0.15)")
    parser.add_argument("--path", choices=("control", "measurement"), default="control",
                        help="which path the delay is added to (control)")
    parser.add_argument("--max", type=float, default=0.3, help="largest added delay, s (0.3)")
    parser.add_argument("--step", type=positive_float, default=0.02,
                        help="delay step, s (0.02)")
    parser.add_argument("--duration", type=positive_float, default=20.0)
    add_engine_arguments(parser)
    parser.add_argument("--out", type=Path, default=Path("runs/delay"))
    parser.add_argument("--quiet", action="store_true")


def _run_delay(args: argparse.Namespace) -> int:
    import numpy as np

    from tools.studies.delay import delay_margin

    out = writable_dir(args.out)
    delays = np.arange(0.0, args.max + 1e-9, args.step)
    if args.case is not None and args.case != KUNDUR_UPFC:
        from emulator.case import load_case
        from tools.studies.grid_benchmark import case_delay_margin

        if args.pod is None:
            raise ValueError("study delay --case: give --pod FILE (study tune-pod --case)")
        margin = case_delay_margin(out, args.case, case_upfc(args, load_case(args.case)),
                                   args.signal, args.pod, list(delays), args.check,
                                   engine_of(args))
        print((out / "delay-margin.md").read_text())
        print(f"wrote {out / 'delay-margin.md'}, delay-margin.json")
        return 0 if margin.margin_s is not None else 1
    refuse_upfc_flags(args)
    result = delay_margin(out, args.scenario, delays, args.duration, path=args.path,
                          engine=engine_of(args))
    print((out / "delay-margin.md").read_text())
    print(f"wrote {out / 'delay-margin.md'}, delay-margin.json, delay-margin.png")
    return 0 if result.margin_s is not None else 1


def _add_grid_benchmark(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--case", default="ieee68", help="a shipped case or a case file "
                        "(ieee68)")
    add_upfc_arguments(parser)
    parser.add_argument("--pod", type=Path, metavar="FILE",
                        help="the POD's parameters (default: tuned here at the nominal point)")
    parser.add_argument("--scales", type=positive_float, nargs="+", default=[0.9, 1.0, 1.1],
                        help="operating points: load and generation scales (0.9 1.0 1.1)")
    parser.add_argument("--settings", nargs="+", default=["none", "pi", "pi+pod", "pi+st"],
                        help="none pi pi+pod pi+st")
    add_engine_arguments(parser)
    parser.add_argument("--out", type=Path, default=Path("runs/grid-benchmark"))
    parser.add_argument("--quiet", action="store_true")


def _run_grid_benchmark(args: argparse.Namespace) -> int:
    from emulator.case import load_case
    from tools.studies.grid_benchmark import IEEE68_DISTURBANCES, grid_benchmark

    case = load_case(args.case)
    upfc = case_upfc(args, case)
    if not upfc:
        raise ValueError(f"study grid-benchmark: case {case.name} has no UPFC; give --upfc "
                         "BRANCH")
    if case.name != "ieee68":
        raise ValueError("study grid-benchmark: its disturbances are the 68-bus system's "
                         f"({', '.join(IEEE68_DISTURBANCES)}); other cases are not "
                         "tabulated yet")
    out = writable_dir(args.out)
    grid_benchmark(out, args.case, upfc, args.signal, args.pod, scales=args.scales,
                   settings=args.settings, engine=engine_of(args))
    print((out / "benchmark.md").read_text())
    print(f"wrote {out / 'benchmark.md'}, benchmark.json")
    return 0


def _add_commission(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--addon", choices=("pi+st", "pi+st-frozen", "pi+st-fixed"),
                        default="pi+st",
                        help="whose model (pi+st: controller/data/two_area_addon_model.json; "
                             "pi+st-frozen: two_area_frozen_model.json; pi+st-fixed: "
                             "two_area_model.json)")
    parser.add_argument("--condition", default="II", help="I, II, III or IV (II)")
    parser.add_argument("--amplitude", type=positive_float,
                        help="PRBS amplitude on delta m_se (pi+st: its own, 0.055; "
                             "fixed: 0.05)")
    parser.add_argument("--duration", type=positive_float,
                        help="probing seconds (pi+st: its own, 40; fixed: 18.5)")
    parser.add_argument("--seed", type=int, default=1,
                        help="PRBS seed (fixed) or ambient seed (pi+st)")
    parser.add_argument("--out", type=Path,
                        help="the model JSON (default: runs/commission/...)")


def _run_commission(args: argparse.Namespace) -> int:
    from controller.addon import save_model
    from controller.profiles import WARM_MODEL_FILES
    from tools.studies.commission import Probe, commission, commission_addon, write_model

    if args.addon in WARM_MODEL_FILES:
        model = commission_addon(args.condition, args.seed, args.amplitude, args.duration,
                                 variant=args.addon)
        path = save_model(model, args.out or Path("runs/commission")
                          / WARM_MODEL_FILES[args.addon])
        print(json.dumps({k: model[k] for k in ("theta", "mode", "validity",
                                                 "commissioned_at_s")}, indent=2))
    else:
        probe = Probe(condition=args.condition, seed=args.seed,
                      **{k: v for k, v in (("amplitude", args.amplitude),
                                           ("duration_s", args.duration)) if v is not None})
        model = commission(probe)
        path = write_model(model, args.out or Path("runs/commission/two_area_model.json"))
        print(json.dumps({k: model[k] for k in ("theta", "fit_residual_rms", "signal_rms",
                                                 "modes")}, indent=2))
    print(f"wrote {path}")
    return 0


def _add_adaptive(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("runs/adaptive"), help="output folder")
    parser.add_argument("--quick", action="store_true",
                        help="the bench's reduced study (2 conditions, A, 2 quiet times, "
                             "1 seed)")
    parser.add_argument("--seeds", type=positive_int, help="ambient seeds 1..N (default 3)")
    parser.add_argument("--settings", metavar="LIST",
                        help="comma-separated settings to run (default: all; pi is always "
                             "run, every ratio is to it)")
    parser.add_argument("--st-params", type=json_object, metavar="JSON",
                        help="the self-tuning add-on's overrides (pi+st, its warm start, the "
                             "oracle), e.g. '{\"noise_order\": 0, \"pem\": false}'")
    add_engine_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _run_adaptive(args: argparse.Namespace) -> int:
    from controller.addon import addon_config
    from tools.studies.adaptive import SETTINGS, AdaptiveStudy, reduced, run_study

    study = reduced() if args.quick else AdaptiveStudy()
    if args.seeds:
        study = dataclasses.replace(study, seeds=tuple(range(1, args.seeds + 1)))
    if args.settings:
        chosen = args.settings.split(",")
        unknown = sorted(set(chosen) - set(SETTINGS))
        if unknown:
            raise ValueError(f"unknown settings {unknown}; the study's: {', '.join(SETTINGS)}")
        study = dataclasses.replace(study, settings=tuple(s for s in SETTINGS
                                                          if s == "pi" or s in chosen))
    if args.st_params:
        addon_config(args.st_params)  # a bad override fails before any worker starts
        study = dataclasses.replace(study, addon=tuple(sorted(args.st_params.items())))
    out = writable_dir(args.out)
    result = run_study(out, study, engine_of(args))
    print((out / "adaptive.md").read_text(), end="")
    print(f"wrote {out / 'adaptive.md'}, adaptive.json, adaptive.csv and "
          f"{len(result.figures)} figures in {out / 'figures'} "
          f"({result.meta['wall_s'] / 60:.1f} min)")
    return 0


def _add_pi_gains(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("runs/pi-gains"),
                        help="output folder")
    add_engine_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _run_pi_gains(args: argparse.Namespace) -> int:
    from tools.studies.pi_gains import pi_gains

    out = writable_dir(args.out)
    pi_gains(out, engine_of(args))
    print((out / "pi-gains.md").read_text(), end="")
    print(f"wrote {out / 'pi-gains.md'}, pi-gains.json")
    return 0


def _add_crls(parser: argparse.ArgumentParser) -> None:
    _add_table_i_runs(parser, "runs/crls")
    add_engine_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _run_crls(args: argparse.Namespace) -> int:
    from tools.studies.crls import crls_study

    out = writable_dir(args.out)
    crls_study(out, args.runs.split(","), args.duration, engine_of(args))
    print((out / "crls.md").read_text(), end="")
    print(f"wrote {out / 'crls.md'}, crls.json")
    return 0


STUDIES = (
    ("table2", "Table II: inter-area damping, none / pi / pi+st, every Table I run, in "
     "parallel", _add_table2, _run_table2),
    ("tune-pi", "Nelder-Mead over the series PI gains at one condition (the paper's simplex, "
     "ref. [19])", _add_tune_pi, _run_tune_pi),
    ("tune-pod", "the lead-lag POD tuned by the residue method on the linearised plant (the "
     "inter-area damping target by the eigenvalues)", _add_tune_pod, _run_tune_pod),
    ("delay", "the add-on's delay margin: damping against an added control delay",
     _add_delay, _run_delay),
    ("pi-gains", "Table IV's PI gains on this model, one loop at a time, by the "
     "eigenvalues (and the other readings of the table)", _add_pi_gains, _run_pi_gains),
    ("crls", "the paper's RLS against its constrained RLS through every Table I run (the "
     "add-on's guard on and off)", _add_crls, _run_crls),
    ("commission", "commission an add-on at one condition: the self-tuning one commissions "
     "itself (its probe, ambient on); the fixed one is probed open loop and fitted offline",
     _add_commission, _run_commission),
    ("grid-benchmark", "damping control on a case's UPFC (ieee68): none, pi, pi+pod and "
     "pi+st over disturbances and operating points on Dask, eigenvalues and ringdowns",
     _add_grid_benchmark, _run_grid_benchmark),
    ("sweep", "operating-condition sweeps (grid or Latin hypercube) on Dask: one table, "
     "heat maps, resumable", _add_sweep, _run_sweep),
    ("adaptive", "the self-tuning add-on over the P78 x tie grid, disturbances A, E, G after "
     "quiet times, line-out cases, ambient on, against pi, the frozen, fixed and specified "
     "add-ons, a warm start and an "
     "oracle", _add_adaptive, _run_adaptive),
)
"""(name, help, add_arguments, run) of each study: a new study is one entry."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    studies = parser.add_subparsers(dest="study", required=True)
    for name, text, add, run_study in STUDIES:
        sub = studies.add_parser(name, help=text)
        add(sub)
        sub.set_defaults(study_run=run_study)


def run(args: argparse.Namespace) -> int:
    return args.study_run(args)
