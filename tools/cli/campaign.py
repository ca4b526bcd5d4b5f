"""``upfc-hil campaign FILE.toml --law LAW --out DIR``: a damping controller's test campaign,
its criteria judged, JUnit XML and an HTML report written; exit 0 only if every criterion
passes (1: some failed; 130: interrupted, resume with the same command)."""

import argparse
import signal
from pathlib import Path

from tools.cli.arguments import writable_dir
from tools.cli.study import add_engine_arguments, engine_of

HELP = "a controller's test campaign: criteria over cases, JUnit XML and an HTML report"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("campaign", type=Path, metavar="FILE.toml",
                        help="cases, impairments, modes and criteria (docs/GUIDE.md: "
                             "Test campaigns; campaigns/damping-benchmark.toml)")
    parser.add_argument("--law", metavar="SETTING|LAW",
                        help="the controller under test: a setting (pi, pi+pod, pi+st, "
                             "pi+st-frozen, pi+LAW) or a law (NAME, module:factory, "
                             "path.py:factory, fmu:PATH.fmu) as pi's add-on")
    parser.add_argument("--law-param", action="append", metavar="KEY=VALUE",
                        help="a keyword argument of the law's factory (repeat; TOML values)")
    parser.add_argument("--law-file", type=Path, metavar="FILE.toml",
                        help="law = \"...\" and a [params] table (--law-param on top)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="results folder; a second call resumes the cases not done")
    add_engine_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def run(args: argparse.Namespace) -> int:
    from controller.laws import law_choice
    from tools.campaigns.report import score_rows
    from tools.campaigns.runner import run_campaign
    from tools.campaigns.spec import load_campaign

    spec = load_campaign(args.campaign)
    choice = law_choice(args.law, args.law_param, args.law_file)
    if choice is None:
        raise ValueError("campaign: give the controller under test, --law or --law-file")
    law, params = choice
    signal.signal(signal.SIGTERM, _interrupt)  # stopped like Ctrl-C: what is done is reported
    result = run_campaign(spec, law, writable_dir(args.out), params, engine_of(args))
    print(result.paths["scorecard"].read_text(), end="")
    print(f"{len(score_rows(result))} criteria rows; wrote {result.paths['report']}, "
          f"{result.paths['junit'].name}, {result.paths['results'].name}")
    if result.interrupted:
        print("interrupted: the finished cases are kept; run the same command to resume")
        return 130
    return 0 if result.passed else 1
