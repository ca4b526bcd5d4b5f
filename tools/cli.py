"""The ``upfc-hil`` command line: one subcommand per tool."""

import argparse
import json
import sys
from pathlib import Path

from tools.arguments import positive_float, positive_int


def _writable_dir(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SystemExit(
            f"upfc-hil: cannot write to output folder {path}: {exc.strerror}") from None
    return path


def _print_siso(summary: dict) -> None:
    rows = [
        ("seed", summary["seed"]),
        ("stable", summary["stable"]),
        ("samples run", f"{summary['samples_run']} / {summary['n_samples']}"),
        ("param error at 1 s", summary["param_error_1s"]),
        ("param error at 10 s", summary["param_error_10s"]),
        ("param error at end", summary["param_error_end"]),
        ("tracking RMS, last 30 s", summary["tracking_rms_last_30s"]),
        ("max |u|", summary["max_abs_u"]),
        ("alpha range", summary["alpha_range"]),
        ("alpha outside feasible set", summary["alpha_outside_feasible"]),
        ("controller counters", summary["controller_counters"]),
        ("faster than real time", f"{summary['real_time_factor']:.0f}x"),
    ]
    for name, value in rows:
        if isinstance(value, float):
            value = f"{value:.4g}"
        print(f"  {name:<28} {value}")


def _cmd_siso(args: argparse.Namespace) -> int:
    from tools.siso import SisoCase, run_siso, sweep, write_outputs

    fields = {"duration": args.duration, "alpha_min": args.alpha_min, "u_limit": args.u_limit,
              "noise_std": args.noise_std}
    out = _writable_dir(args.out)
    if args.sweep:
        result = sweep(range(1, args.sweep + 1), **fields)
        (out / "siso-sweep.json").write_text(json.dumps(result, indent=2) + "\n")
        brief = {k: v for k, v in result.items() if k != "runs"}
        print(json.dumps(brief, indent=2))
        print(f"wrote {out / 'siso-sweep.json'}")
        return 0 if result["stable"] == len(result["seeds"]) else 1
    run = run_siso(SisoCase(seed=args.seed, **fields))
    paths = write_outputs(run, out)
    print(f"SISO test plant (21), {args.duration:g} s at Ts = 20 ms, alpha_min = {args.alpha_min}")
    _print_siso(run.summary)
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if run.summary["stable"] else 1


def _addon_model(args: argparse.Namespace) -> dict | None:
    from controller.addon import load_model

    return None if args.model_in is None else load_model(args.model_in)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from bridge.wire import ADDON_VARIANTS, LAYOUT_TWO_AREA
    from controller.addon import save_model
    from controller.profiles import addon_overrides
    from emulator.scenarios import load_scenario, with_ambient
    from tools.simulate import make_plant, simulate, write_outputs

    scenario = load_scenario(args.scenario)
    if args.ambient or args.ambient_seed is not None:
        scenario = with_ambient(scenario, args.ambient_seed)
    overrides = (addon_overrides(LAYOUT_TWO_AREA, args.controller, probe=not args.no_probe)
                 if args.controller in ADDON_VARIANTS else None)
    plant = make_plant(scenario, args.controller, args.dt, args.loads, args.saturation)
    result = simulate(scenario, args.controller, dt=args.dt, duration=args.duration,
                      plant=plant, st_params=overrides, addon_model=_addon_model(args))
    paths = write_outputs(result, _writable_dir(args.out)) if args.out else {}
    if args.model_out:
        if result.model is None:
            raise ValueError(f"no self-tuning model in service at the end of the run to write "
                             f"to {args.model_out} (controller {args.controller})")
        paths["model"] = save_model(result.model, args.model_out, scenario=scenario.name,
                                    made_by="upfc-hil simulate --model-out")
    summary = {**result.summary, "outputs": {k: str(v) for k, v in paths.items()}}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{scenario.name} with {args.controller}: {summary['steps']} steps of "
              f"{args.dt * 1e3:g} ms in {summary['wall_s']:.3f} s "
              f"({summary['real_time_factor']:.0f}x real time)")
        for key in ("completed", "p78_initial_mw", "p78_final_mw", "p78_swing_first_5s_mw",
                    "p78_swing_last_5s_mw", "max_speed_deviation", "max_abs_delta_m_se",
                    "alpha_range", "addon_mode", "addon_events"):
            if key not in summary:
                continue
            value = summary[key]
            print(f"  {key:<26} {value:.4g}" if isinstance(value, float)
                  else f"  {key:<26} {value}")
        if paths:
            print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if result.summary["completed"] else 1


def _cmd_modes(args: argparse.Namespace) -> int:
    from emulator.modes import electromechanical_modes, jacobian
    from emulator.scenarios import CONDITIONS
    from emulator.two_area import MachineModel, TwoAreaPlant

    options = {"machine": MachineModel(saturation=args.saturation), "load_model": args.loads}
    if args.condition == "textbook":
        plant = TwoAreaPlant(None, "none", **options)
        args.controller = "none (no UPFC)"
    elif args.condition in CONDITIONS:
        plant = TwoAreaPlant(CONDITIONS[args.condition], args.controller, **options)
    else:
        raise ValueError(f"unknown condition {args.condition!r}: use textbook or one of "
                         f"{', '.join(CONDITIONS)}")
    names = [g.name for g in plant.network.generators]
    modes = electromechanical_modes(jacobian(plant.f, plant.x0), names)
    if args.json:
        print(json.dumps({"condition": args.condition, "controller": args.controller,
                          "modes": [m.as_dict() for m in modes]}, indent=2))
        return 0
    print(f"electromechanical modes, {args.condition}, controller {args.controller}")
    print(f"  {'freq (Hz)':>9}  {'damping (%)':>11}  participants")
    for m in modes:
        print(f"  {m.freq_hz:9.3f}  {100 * m.damping_ratio:11.2f}  {', '.join(m.participants)}")
    return 0


def _realtime_options(args: argparse.Namespace) -> dict:
    return {"priority": args.rt_priority, "cpu": args.cpu, "lock_memory": args.mlock,
            "viewer": args.viewer}


def _secured_session(args: argparse.Namespace, role: str, listen: bool):
    """The process's SessionOptions, with authentication / TLS when asked for."""
    import dataclasses

    from bridge.security import security_from_args
    from bridge.session import options_from_args

    security = security_from_args(args, role, args.prefix)
    endpoint = (f"{'tls' if args.tls_dir else 'tcp'}/127.0.0.1:{args.port}",)
    options = (options_from_args(args, default_listen=endpoint) if listen
               else options_from_args(args, default_connect=endpoint))
    return dataclasses.replace(options, security=security)


def _cmd_emulator(args: argparse.Namespace) -> int:
    from emulator.process import Emulator, EmulatorOptions

    options = EmulatorOptions(
        scenario=args.scenario, out=_writable_dir(args.out), prefix=args.prefix,
        run_id=args.run_id, duration=args.duration, dt=args.dt, mode=args.mode,
        publish_every=args.publish_every, watchdog_periods=args.watchdog_periods,
        wait_peer_s=args.wait_peer, seed=args.seed, setting=args.controller,
        ambient=args.ambient, ambient_seed=args.ambient_seed,
        answer_window=args.answer_window, delay_s=args.delay, jitter_s=args.delay_jitter,
        delay_seed=args.delay_seed, meas_delay_s=args.meas_delay,
        meas_jitter_s=args.meas_delay_jitter,
        session=_secured_session(args, "emulator", listen=True), **_realtime_options(args))
    return Emulator(options).run()


def _cmd_controller(args: argparse.Namespace) -> int:
    from controller.process import ControllerOptions, ControllerProcess

    options = ControllerOptions(
        out=_writable_dir(args.out), prefix=args.prefix, run_id=args.run_id, ts=args.ts,
        deadline=args.deadline, mode=args.mode, duration=args.duration,
        wait_peer_s=args.wait_peer, addon=args.addon, u_limit=args.u_limit,
        alpha_min=args.alpha_min, probe=not args.no_probe, model_in=args.model_in,
        model_out=args.model_out,
        session=_secured_session(args, "controller", listen=False), **_realtime_options(args))
    return ControllerProcess(options).run()


def _cmd_run(args: argparse.Namespace) -> int:
    from tools.run import run_pair

    rt = []
    if args.rt_priority is not None:
        rt += ["--rt-priority", str(args.rt_priority)]
    if args.mlock:
        rt += ["--mlock"]
    viewer = args.viewer
    if args.spawn:
        from tools.view import spawn_viewer

        viewer = spawn_viewer()
    if viewer:
        rt += ["--viewer", viewer]
    if args.secure or args.credentials or args.tls_dir:
        rt += ["--secure", *(["--credentials", str(args.credentials)] if args.credentials
                             else []), *(["--tls-dir", str(args.tls_dir)] if args.tls_dir
                                         else [])]
    emulator_extra = [*rt, *(["--cpu", "0"] if args.pin else []),
                      "--controller", args.controller,
                      *(["--ambient"] if args.ambient else []),
                      *(["--ambient-seed", str(args.ambient_seed)]
                        if args.ambient_seed is not None else [])]
    controller_extra = [*rt, *(["--cpu", "1"] if args.pin else []),
                        "--addon", args.controller,
                        *(["--no-probe"] if args.no_probe else []),
                        *(["--model-in", str(args.model_in)] if args.model_in else []),
                        *(["--model-out", str(args.model_out)] if args.model_out else [])]
    return run_pair(args.scenario, args.duration, _writable_dir(args.out), args.mode,
                    emulator_extra, controller_extra,
                    scheme="tls" if args.tls_dir else "tcp")


def _cmd_stats(args: argparse.Namespace) -> int:
    from bridge.stats import format_table
    from tools.run import load_stats

    stats = load_stats(args.dir)
    if not stats:
        raise ValueError(f"no emulator-stats.json or controller-stats.json in {args.dir}")
    print(json.dumps(stats, indent=2) if args.json else format_table(stats))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from tools.bench import run_bench

    result = run_bench(repeats=args.repeats, jit=not args.no_jit, hil_s=args.hil,
                       study=args.study, soak_s=args.soak)
    text = json.dumps(result, indent=2) + "\n"
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(text, end="")
    return 0


def _cmd_prony(args: argparse.Namespace) -> int:
    from tools.ringdown import analyse, format_table, load_csv_column, require_oscillation

    t, x = load_csv_column(args.file, args.column, args.time_column)
    fit = analyse(t, x, start=args.start, end=args.end, max_order=args.max_order)
    require_oscillation(fit)
    print(json.dumps(fit.as_dict(), indent=2) if args.json else format_table(fit))
    return 0


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("expected a JSON object such as '{\"rho_inf\": 0.99}'")
    return value


def _cmd_study_table2(args: argparse.Namespace) -> int:
    from tools.study import load_tuned_gains, table2

    tuned = load_tuned_gains(args.tuned_gains) if args.tuned_gains else None
    out = _writable_dir(args.out)
    result = table2(out, scenarios=args.runs.split(","), duration_s=args.duration, dt=args.dt,
                    tuned_gains=tuned, st_params=args.st_params, workers=args.workers,
                    progress=not args.quiet)
    print((out / "table2.md").read_text(), end="")
    print(f"wrote {out / 'table2.md'}, table2.csv, table2.json, "
          f"{len(result['figures'])} figures in {out / 'figures'}, runs in {out / 'runs'} "
          f"({result['meta']['wall_s']:.0f} s)")
    return 0


def _cmd_study_tune_pi(args: argparse.Namespace) -> int:
    from tools.study import tune_pi

    out = _writable_dir(args.out)

    def progress(n: int, value: float, gains: dict) -> None:
        if not args.quiet:
            print(f"  evaluation {n:3d}: objective {value:.5f}  "
                  + "  ".join(f"{k}={v:.4g}" for k, v in gains.items()), flush=True)

    result = tune_pi(args.condition, args.gains.split(","), args.duration, args.dt,
                     args.max_evals, progress)
    path = out / "tune-pi.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("initial_gains", "initial_objective",
                                              "tuned_gains", "tuned_objective", "evaluations",
                                              "wall_s")}, indent=2))
    print(f"wrote {path} (use: upfc-hil study table2 --tuned-gains {path})")
    return 0


def _cmd_study_delay(args: argparse.Namespace) -> int:
    import numpy as np

    from tools.study import delay_margin

    out = _writable_dir(args.out)
    delays = np.arange(0.0, args.max + 1e-9, args.step)
    result = delay_margin(out, args.scenario, delays, args.duration, args.workers,
                          progress=not args.quiet, path=args.path)
    print((out / "delay-margin.md").read_text())
    print(f"wrote {out / 'delay-margin.md'}, delay-margin.json, delay-margin.png")
    return 0 if result["margin_s"] is not None else 1


def _cmd_study_commission(args: argparse.Namespace) -> int:
    from controller.addon import save_model
    from tools.commission import Probe, commission, commission_addon, write_model

    if args.addon == "pi+st":
        model = commission_addon(args.condition, args.seed, args.amplitude, args.duration)
        path = save_model(model, args.out or Path("runs/commission/two_area_addon_model.json"))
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


def _cmd_study_adaptive(args: argparse.Namespace) -> int:
    import dataclasses

    from tools.adaptive_study import AdaptiveStudy, reduced, run_study

    study = reduced() if args.quick else AdaptiveStudy()
    if args.seeds:
        study = dataclasses.replace(study, seeds=tuple(range(1, args.seeds + 1)))
    out = _writable_dir(args.out)
    result = run_study(out, study, workers=args.workers, progress=not args.quiet)
    print((out / "adaptive.md").read_text(), end="")
    print(f"wrote {out / 'adaptive.md'}, adaptive.json, adaptive.csv and "
          f"{len(result['figures'])} figures in {out / 'figures'} "
          f"({result['meta']['wall_s'] / 60:.1f} min)")
    return 0


def _cmd_hostile(args: argparse.Namespace) -> int:
    from bridge.session import options_from_args
    from tools.hostile import attack

    session = options_from_args(args, default_connect=(f"tcp/127.0.0.1:{args.port}",))
    print(json.dumps(attack(args.prefix, session, args.frames, args.seed, args.wait_peer),
                     indent=2))
    return 0


def _cmd_keys(args: argparse.Namespace) -> int:
    from bridge.security import make_certificates, write_credentials

    out = _writable_dir(args.out)
    credentials = write_credentials(out / "credentials")
    hosts = tuple(args.host or ("127.0.0.1", "localhost"))
    pki = make_certificates(out / "pki", hosts)
    print(f"wrote {credentials} (passwords for {', '.join(pki)}; mode 0600) and the "
          f"certificates in {out / 'pki'} for {', '.join(hosts)}")
    print(f"use: upfc-hil run ... --credentials {credentials} [--tls-dir {out / 'pki'}]")
    return 0


def _cmd_repair(args: argparse.Namespace) -> int:
    from tools.repair import repair

    for name, what in repair(args.dir).items():
        print(f"{name}: {what}")
    return 0


def add_addon_arguments(command: argparse.ArgumentParser) -> None:
    """The self-tuning add-on's switches (batch runs and the controller process)."""
    command.add_argument("--no-probe", action="store_true",
                         help="pi+st never excites the plant: it waits for natural excitation "
                              "to identify it")
    command.add_argument("--model-in", type=Path, metavar="FILE",
                         help="start pi+st warm from this model (from --model-out)")
    command.add_argument("--model-out", type=Path, metavar="FILE",
                         help="write pi+st's model in service at the end of the run")


def add_ambient_arguments(command: argparse.ArgumentParser) -> None:
    command.add_argument("--ambient", action="store_true",
                         help="ambient excitation on: seeded load fluctuations at buses 7 and "
                              "9 (the scenario file's \"ambient\", or the defaults)")
    command.add_argument("--ambient-seed", type=int, metavar="N",
                         help="seed of the ambient excitation (implies --ambient)")


def build_parser() -> argparse.ArgumentParser:
    from bridge.wire import ADDON_VARIANTS

    parser = argparse.ArgumentParser(
        prog="upfc-hil",
        description="Real-time HIL bench for adaptive (self-tuning) UPFC oscillation damping.")
    sub = parser.add_subparsers(dest="command", required=True)

    siso = sub.add_parser("siso", help="the paper's SISO test (Section III-C), batch mode")
    siso.add_argument("--duration", type=positive_float, default=60.0, help="seconds (60)")
    siso.add_argument("--seed", type=int, default=1, help="noise seed (1)")
    siso.add_argument("--sweep", type=positive_int, metavar="K",
                      help="run seeds 1..K and write the aggregate instead of one run")
    siso.add_argument("--alpha-min", type=float, default=-1.0,
                      help="lower alpha bound; -1 = the full stable interval (SPEC-ST 7.4a)")
    siso.add_argument("--u-limit", type=positive_float, default=1.0, help="|u| limit (1.0)")
    siso.add_argument("--noise-std", type=float, default=0.001, help="equation noise (0.001)")
    siso.add_argument("--out", type=Path, default=Path("runs/siso"), help="output folder")
    siso.set_defaults(func=_cmd_siso)

    simulate = sub.add_parser("simulate", help="batch run of a scenario (I-A ... IV-G, "
                              "textbook, or a JSON file), faster than real time")
    simulate.add_argument("scenario", help="I-A ... IV-G, textbook, or a scenario .json file")
    simulate.add_argument("--controller", choices=("none", "pi", *ADDON_VARIANTS), default="pi",
                          help="pi+st: the self-tuning add-on; pi+st-fixed: the first round's "
                               "add-on; pi+st-spec: the paper's as SPEC-ST specifies it")
    simulate.add_argument("--duration", type=positive_float,
                          help="seconds (default: the scenario's, 20)")
    simulate.add_argument("--dt", type=positive_float, default=1e-3, help="step (0.001 s)")
    simulate.add_argument("--out", type=Path, help="write run.csv and run.rrd here")
    simulate.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_addon_arguments(simulate)
    add_ambient_arguments(simulate)
    simulate.set_defaults(func=_cmd_simulate)

    modes = sub.add_parser("modes", help="electromechanical modes of the linearised plant")
    modes.add_argument("condition", help="textbook, I, II, III or IV")
    modes.add_argument("--controller", choices=("none", "pi"), default="pi")
    modes.add_argument("--json", action="store_true", help="print the modes as JSON")
    for command in (simulate, modes):
        command.add_argument("--loads", choices=("impedance", "current-p"),
                             default="impedance",
                             help="constant impedance (default, the paper's) or constant-"
                                  "current P with constant-impedance Q (the textbook's)")
        command.add_argument("--saturation", action="store_true",
                             help="the textbook's exponential d-axis saturation")
    modes.set_defaults(func=_cmd_modes)

    from bridge.security import add_security_arguments

    def process_arguments(command: argparse.ArgumentParser) -> None:
        from bridge.session import DEFAULT_PORT, add_session_arguments

        command.add_argument("--out", type=Path, default=Path("runs/rt"), help="run folder")
        command.add_argument("--prefix", default="upfc-hil/default",
                             help="key-expression prefix naming the run")
        command.add_argument("--run-id", default="default",
                             help="Rerun recording id shared by both processes")
        command.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
        command.add_argument("--port", type=int, default=DEFAULT_PORT,
                             help="loopback port when no --listen/--connect is given")
        command.add_argument("--wait-peer", type=positive_float, default=20.0,
                             help="seconds to wait for the other process (20)")
        command.add_argument("--rt-priority", type=int, metavar="P",
                             help="SCHED_FIFO priority (root); warns when refused")
        command.add_argument("--cpu", type=int, help="pin to this CPU")
        command.add_argument("--mlock", action="store_true", help="mlockall")
        command.add_argument("--viewer", metavar="URL",
                             help="also stream the recording to a live Rerun viewer, e.g. "
                                  "rerun+http://127.0.0.1:9876/proxy")
        add_session_arguments(command)
        add_security_arguments(command)

    emulator = sub.add_parser("emulator", help="the plant, paced in real time (or lockstep)")
    emulator.add_argument("--scenario", default="I-A", help="siso, textbook, I-A ... IV-G "
                          "or a scenario file")
    emulator.add_argument("--duration", type=positive_float, default=20.0)
    emulator.add_argument("--dt", type=positive_float, default=1e-3,
                          help="plant step (the SISO plant steps at its 20 ms)")
    emulator.add_argument("--publish-every", type=positive_int, default=1,
                          help="publish a measurement every N steps (real time)")
    emulator.add_argument("--watchdog-periods", type=positive_int, default=3,
                          help="controller periods without a valid control before the "
                               "add-on input returns to 0")
    emulator.add_argument("--controller", choices=("none", "pi", *ADDON_VARIANTS),
                          default="pi+st",
                          help="UPFC control setting of the plant (the add-on comes over "
                               "the wire; every pi+st variant is PI plus the add-on input)")
    add_ambient_arguments(emulator)
    emulator.add_argument("--seed", type=int, default=1, help="SISO noise seed")
    emulator.add_argument("--delay", type=float, default=0.0, metavar="S",
                          help="added transport delay of each control, plant seconds (0)")
    emulator.add_argument("--delay-jitter", type=float, default=0.0, metavar="S",
                          help="plus a seeded random extra delay of up to S seconds (0)")
    emulator.add_argument("--meas-delay", type=float, default=0.0, metavar="S",
                          help="added transport delay of each published measurement (0)")
    emulator.add_argument("--meas-delay-jitter", type=float, default=0.0, metavar="S")
    emulator.add_argument("--delay-seed", type=int, default=1,
                          help="seed of both paths' jitter (1)")
    emulator.add_argument("--answer-window", type=float, metavar="S",
                          help="at a controller sample, wait up to this long for the answer "
                               "before stepping (default: 5 ms for the SISO plant, whose step "
                               "is the controller's period; 0 for a faster plant)")
    process_arguments(emulator)
    emulator.set_defaults(func=_cmd_emulator)

    controller = sub.add_parser("controller", help="the self-tuning controller on its clock")
    controller.add_argument("--ts", type=positive_float, default=0.02, help="sample time")
    controller.add_argument("--deadline", type=positive_float, default=0.002,
                            help="publish within this long of the wake-up deadline")
    controller.add_argument("--duration", type=positive_float,
                            help="stop after this long (default: when the emulator stops)")
    controller.add_argument("--addon", choices=ADDON_VARIANTS, default="pi+st",
                            help="the two-area plant's add-on (pi+st: the self-tuning one)")
    controller.add_argument("--alpha-min", type=float, help="override the plant profile")
    controller.add_argument("--u-limit", type=positive_float, help="override the profile")
    add_addon_arguments(controller)
    process_arguments(controller)
    controller.set_defaults(func=_cmd_controller)

    run = sub.add_parser("run", help="emulator and controller as two supervised processes")
    run.add_argument("--scenario", default="I-A")
    run.add_argument("--duration", type=positive_float, default=30.0)
    run.add_argument("--out", type=Path, default=Path("runs/rt"))
    run.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    run.add_argument("--rt-priority", type=int, metavar="P", help="SCHED_FIFO for both")
    run.add_argument("--pin", action="store_true", help="emulator on CPU 0, controller on 1")
    run.add_argument("--mlock", action="store_true")
    run.add_argument("--controller", choices=ADDON_VARIANTS, default="pi+st",
                     help="the add-on the controller runs (pi+st: the self-tuning one)")
    add_addon_arguments(run)
    add_ambient_arguments(run)
    add_security_arguments(run)
    live = run.add_mutually_exclusive_group()
    live.add_argument("--spawn", action="store_true",
                      help="start a Rerun viewer (bound to 127.0.0.1) and stream both "
                           "processes' recordings to it live")
    live.add_argument("--viewer", metavar="URL",
                      help="stream both recordings to a running viewer at this gRPC URL")
    run.set_defaults(func=_cmd_run)

    stats = sub.add_parser("stats", help="print a run folder's deadline statistics")
    stats.add_argument("dir", type=Path)
    stats.add_argument("--json", action="store_true")
    stats.set_defaults(func=_cmd_stats)

    bench = sub.add_parser("bench", help="controller and plant costs, JIT start-up (JSON)")
    bench.add_argument("--repeats", type=positive_int, default=5,
                       help="passes over the 60 s SISO trace (5)")
    bench.add_argument("--out", type=Path, help="also write the JSON here")
    bench.add_argument("--no-jit", action="store_true",
                       help="skip the cold/warm JIT start-up measurement (~10 s)")
    bench.add_argument("--hil", type=float, default=0.0, metavar="S",
                       help="also run the real-time HIL benchmark, S seconds per case "
                            "(idle, loaded); make bench uses 60")
    bench.add_argument("--soak", type=float, default=0.0, metavar="S",
                       help="also soak each plant (I-A, siso) for S seconds in real time "
                            "(make soak: 1800)")
    bench.add_argument("--study", action="store_true",
                       help="also time the whole Table II study (make bench does)")
    bench.set_defaults(func=_cmd_bench)

    prony = sub.add_parser("prony", help="modes of a ringdown in a CSV column (matrix pencil)")
    prony.add_argument("file", type=Path, help="CSV with a header row")
    prony.add_argument("--column", required=True, help="the signal's column, e.g. p78_mw")
    prony.add_argument("--time-column", help="default: t or time, else the first column")
    prony.add_argument("--start", type=float, help="window start (s); default: the first sample")
    prony.add_argument("--end", type=float, help="window end (s); default: the last sample")
    prony.add_argument("--max-order", type=positive_int, help="most exponentials in the model")
    prony.add_argument("--json", action="store_true",
                       help='print {"modes": [...], "fit": {...}} as JSON')
    prony.set_defaults(func=_cmd_prony)

    study = sub.add_parser("study", help="the paper's studies over batch runs")
    studies = study.add_subparsers(dest="study", required=True)
    from emulator.scenarios import TABLE_I

    t2 = studies.add_parser("table2", help="Table II: inter-area damping, none / pi / pi+st, "
                            "every Table I run, in parallel")
    t2.add_argument("--out", type=Path, default=Path("runs/table2"), help="output folder")
    t2.add_argument("--runs", default=",".join(TABLE_I),
                    help=f"comma-separated runs (default: {','.join(TABLE_I)})")
    t2.add_argument("--duration", type=positive_float, default=20.0, help="seconds (20)")
    t2.add_argument("--dt", type=positive_float, default=1e-3, help="plant step (0.001 s)")
    t2.add_argument("--tuned-gains", type=Path, metavar="FILE",
                    help="tune-pi.json: adds a pi-tuned column")
    t2.add_argument("--st-params", type=_json_object, metavar="JSON",
                    help="self-tuning controller overrides, e.g. '{\"alpha_min\": 0.8}'")
    t2.add_argument("--workers", type=positive_int, help="worker processes (default: cores)")
    t2.add_argument("--quiet", action="store_true", help="no progress bar")
    t2.set_defaults(func=_cmd_study_table2)

    tune = studies.add_parser("tune-pi", help="Nelder-Mead over the series PI gains at one "
                              "condition (the paper's simplex, ref. [19])")
    tune.add_argument("--condition", default="II", help="I, II, III or IV (II)")
    tune.add_argument("--gains", default="kp_p,ki_p,kp_q,ki_q",
                      help="which series PI gains to tune (default: all four)")
    tune.add_argument("--duration", type=positive_float, default=15.0, help="seconds per run")
    tune.add_argument("--dt", type=positive_float, default=1e-3)
    tune.add_argument("--max-evals", type=positive_int, default=80,
                      help="objective evaluations (each one batch run per disturbance)")
    tune.add_argument("--out", type=Path, default=Path("runs/tune-pi"), help="output folder")
    tune.add_argument("--quiet", action="store_true", help="no line per evaluation")
    tune.set_defaults(func=_cmd_study_tune_pi)

    dm = studies.add_parser("delay", help="the add-on's delay margin: damping against an "
                            "added control delay")
    dm.add_argument("--scenario", default="I-A")
    dm.add_argument("--path", choices=("control", "measurement"), default="control",
                    help="which path the delay is added to (control)")
    dm.add_argument("--max", type=float, default=0.3, help="largest added delay, s (0.3)")
    dm.add_argument("--step", type=positive_float, default=0.02, help="delay step, s (0.02)")
    dm.add_argument("--duration", type=positive_float, default=20.0)
    dm.add_argument("--workers", type=positive_int)
    dm.add_argument("--out", type=Path, default=Path("runs/delay"))
    dm.add_argument("--quiet", action="store_true")
    dm.set_defaults(func=_cmd_study_delay)

    com = studies.add_parser("commission", help="commission an add-on at one condition: the "
                             "self-tuning one commissions itself (its probe, ambient on); the "
                             "fixed one is probed open loop and fitted offline")
    com.add_argument("--addon", choices=("pi+st", "pi+st-fixed"), default="pi+st",
                     help="whose model (pi+st: controller/data/two_area_addon_model.json; "
                          "pi+st-fixed: controller/data/two_area_model.json)")
    com.add_argument("--condition", default="II", help="I, II, III or IV (II)")
    com.add_argument("--amplitude", type=positive_float,
                     help="PRBS amplitude on delta m_se (pi+st: its own, 0.055; fixed: 0.05)")
    com.add_argument("--duration", type=positive_float,
                     help="probing seconds (pi+st: its own, 40; fixed: 18.5)")
    com.add_argument("--seed", type=int, default=1,
                     help="PRBS seed (fixed) or ambient seed (pi+st)")
    com.add_argument("--out", type=Path, help="the model JSON (default: runs/commission/...)")
    com.set_defaults(func=_cmd_study_commission)

    ad = studies.add_parser("adaptive", help="the self-tuning add-on over the P78 x tie "
                            "grid, disturbances A, E, G after quiet times, line-out cases, "
                            "ambient on, against pi, pi+st-fixed, a warm start and an oracle")
    ad.add_argument("--out", type=Path, default=Path("runs/adaptive"), help="output folder")
    ad.add_argument("--quick", action="store_true",
                    help="the bench's reduced study (2 conditions, A, 2 quiet times, 1 seed)")
    ad.add_argument("--seeds", type=positive_int, help="ambient seeds 1..N (default 3)")
    ad.add_argument("--workers", type=positive_int, help="worker processes (default: cores)")
    ad.add_argument("--quiet", action="store_true", help="no progress bar")
    ad.set_defaults(func=_cmd_study_adaptive)

    keys = sub.add_parser("keys", help="make a run's credentials (random passwords) and TLS "
                          "certificates for authenticated actuation")
    keys.add_argument("--out", type=Path, required=True, help="folder (made private)")
    keys.add_argument("--host", action="append", default=None,
                      help="host name or address the certificates are for (repeatable; "
                           "default 127.0.0.1 and localhost)")
    keys.set_defaults(func=_cmd_keys)

    rep = sub.add_parser("repair", help="re-encode the recordings of a killed process "
                         "(SIGKILL leaves them without a footer) so they verify")
    rep.add_argument("dir", type=Path)
    rep.set_defaults(func=_cmd_repair)

    hostile = sub.add_parser("hostile", help="publish malformed and hostile frames on a "
                             "running session's keys (a robustness test)")
    hostile.add_argument("--prefix", default="upfc-hil/default", help="the run's prefix")
    hostile.add_argument("--frames", type=positive_int, default=100_000)
    hostile.add_argument("--seed", type=int, default=1)
    hostile.add_argument("--port", type=int, default=7447,
                         help="loopback port when no --listen/--connect is given")
    hostile.add_argument("--wait-peer", type=positive_float, default=30.0,
                         help="seconds to wait for the run's first frames")
    from bridge.session import add_session_arguments

    add_session_arguments(hostile)
    hostile.set_defaults(func=_cmd_hostile)

    from tools import report as report_tool
    from tools import view as view_tool

    report = sub.add_parser("report", help="render a run folder to DIR/report.md")
    report_tool.add_arguments(report)
    report.set_defaults(func=report_tool.run)

    view = sub.add_parser("view", help="open a run folder's recordings in the Rerun viewer, "
                          "or save a screenshot of them")
    view_tool.add_arguments(view)
    view.set_defaults(func=view_tool.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, RuntimeError) as exc:
        print(f"upfc-hil: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
