"""``upfc-hil stats``: a run folder's deadline statistics."""

import argparse
import json
from pathlib import Path

HELP = "print a run folder's deadline statistics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path)
    parser.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    from bridge.stats import format_table
    from tools.drivers.pair import load_stats

    stats = load_stats(args.dir)
    if not stats:
        raise ValueError(f"no emulator-stats.json or controller-stats.json in {args.dir}")
    print(json.dumps(stats, indent=2) if args.json else format_table(stats))
    return 0
