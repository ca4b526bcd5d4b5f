"""``upfc-hil siso``: the paper's SISO test (Section III-C) in batch mode."""

import argparse
import json
from pathlib import Path

from tools.cli.arguments import positive_float, positive_int, writable_dir

HELP = "the paper's SISO test (Section III-C), batch mode"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=positive_float, default=60.0, help="seconds (60)")
    parser.add_argument("--seed", type=int, default=1, help="noise seed (1)")
    parser.add_argument("--sweep", type=positive_int, metavar="K",
                        help="run seeds 1..K and write the aggregate instead of one run")
    parser.add_argument("--alpha-min", type=float, default=-1.0,
                        help="lower alpha bound; -1 = the full stable interval "
                             "(docs/CONTROLLER-SPEC.md 7.4a)")
    parser.add_argument("--u-limit", type=positive_float, default=1.0, help="|u| limit (1.0)")
    parser.add_argument("--noise-std", type=float, default=0.001, help="equation noise (0.001)")
    parser.add_argument("--out", type=Path, default=Path("runs/siso"), help="output folder")


def _print_summary(summary: dict) -> None:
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


def run(args: argparse.Namespace) -> int:
    from tools.studies.siso import SisoCase, run_siso, sweep, write_outputs

    fields = {"duration": args.duration, "alpha_min": args.alpha_min, "u_limit": args.u_limit,
              "noise_std": args.noise_std}
    out = writable_dir(args.out)
    if args.sweep:
        result = sweep(range(1, args.sweep + 1), **fields)
        (out / "siso-sweep.json").write_text(json.dumps(result, indent=2) + "\n")
        brief = {k: v for k, v in result.items() if k != "runs"}
        print(json.dumps(brief, indent=2))
        print(f"wrote {out / 'siso-sweep.json'}")
        return 0 if result["stable"] == len(result["seeds"]) else 1
    siso_run = run_siso(SisoCase(seed=args.seed, **fields))
    paths = write_outputs(siso_run, out)
    print(f"SISO test plant (21), {args.duration:g} s at Ts = 20 ms, alpha_min = {args.alpha_min}")
    _print_summary(siso_run.summary)
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if siso_run.summary["stable"] else 1
