"""``upfc-hil stats``: a run folder's summary and verdict (``bridge.summary``).

The verdict is judged again from the stats files, with the platform floor and the exit codes
the supervisor recorded in ``run-summary.json`` (the same verdict as at the end of the run);
without that file, with this machine's floor and no exit codes."""

import argparse
import json
from pathlib import Path

HELP = "print a run folder's summary and verdict"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path)
    parser.add_argument("--json", action="store_true",
                        help="the stats files and the verdict as JSON")


def run(args: argparse.Namespace) -> int:
    from bridge.floor import last_floor
    from bridge.run_folder import ROLES, load_run_summary, load_stats, stats_path
    from bridge.summary import print_summary, verdict
    from tools.analysis.run_story import folder_story

    stats = load_stats(args.dir)
    if not stats:
        raise ValueError(f"no {' or '.join(stats_path(Path(), r).name for r in ROLES)} in "
                         f"{args.dir}")
    recorded = load_run_summary(args.dir)
    if recorded is not None and recorded.get("run_id") in {s.get("run_id")
                                                           for s in stats.values()}:
        judged = verdict(stats, recorded.get("floor"), exit_codes=recorded.get("exit_codes"))
    else:
        judged = verdict(stats, last_floor())
    story = folder_story(args.dir, stats)
    if args.json:
        print(json.dumps({**stats, "verdict": judged.as_dict(),
                          "addon": None if story is None else story.as_dict()}, indent=2))
    else:
        print_summary(stats, judged, story=None if story is None else story.lines())
    return 0
