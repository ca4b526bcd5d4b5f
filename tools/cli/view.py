"""``upfc-hil view``: a run folder's recordings in the Rerun viewer, or a screenshot of them
(``tools.recordings.view``)."""

import argparse
from pathlib import Path

from tools.cli.arguments import positive_float
from tools.recordings.view import LOOPBACK, open_viewer, screenshot

HELP = ("open a run folder's recordings in the Rerun viewer, or save a screenshot of "
        "them")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, help="run folder: its *.rrd are opened together")
    how = parser.add_mutually_exclusive_group()
    how.add_argument("--screenshot", type=Path, metavar="FILE.png",
                     help="render in a headless viewer (needs a Vulkan driver, e.g. Mesa's "
                          "llvmpipe) and save the picture instead of opening a window")
    how.add_argument("--web", action="store_true",
                     help=f"serve the web viewer on http://{LOOPBACK}:9090 instead of a window")
    parser.add_argument("--timeout", type=positive_float, default=60.0,
                        help="seconds the screenshot may take (60)")


def run(args: argparse.Namespace) -> int:
    if args.screenshot is not None:
        path = screenshot(args.run_dir, args.screenshot, timeout_s=args.timeout)
        print(f"wrote {path}")
        return 0
    return open_viewer(args.run_dir, web=args.web)
