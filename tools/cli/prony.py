"""``upfc-hil prony``: the modes of a ringdown in a CSV column (matrix pencil)."""

import argparse
import json
from pathlib import Path

from tools.cli.arguments import positive_int

HELP = "modes of a ringdown in a CSV column (matrix pencil)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="CSV with a header row")
    parser.add_argument("--column", required=True, help="the signal's column, e.g. p78_mw")
    parser.add_argument("--time-column", help="default: t or time, else the first column")
    parser.add_argument("--start", type=float, help="window start (s); default: the first sample")
    parser.add_argument("--end", type=float, help="window end (s); default: the last sample")
    parser.add_argument("--max-order", type=positive_int, help="most exponentials in the model")
    parser.add_argument("--json", action="store_true",
                        help='print {"modes": [...], "fit": {...}} as JSON')


def run(args: argparse.Namespace) -> int:
    from tools.analysis.ringdown import analyse, format_table, load_csv_column, require_oscillation

    t, x = load_csv_column(args.file, args.column, args.time_column)
    fit = analyse(t, x, start=args.start, end=args.end, max_order=args.max_order)
    require_oscillation(fit)
    print(json.dumps(fit.as_dict(), indent=2) if args.json else format_table(fit))
    return 0
