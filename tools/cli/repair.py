"""``upfc-hil repair``: re-encode the recordings of a killed process so they verify."""

import argparse
from pathlib import Path

HELP = ("re-encode the recordings of a killed process (SIGKILL leaves them without a footer) "
        "so they verify")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path)


def run(args: argparse.Namespace) -> int:
    from tools.recordings.repair import repair

    for name, what in repair(args.dir).items():
        print(f"{name}: {what}")
    return 0
