"""``upfc-hil hostile``: malformed and hostile frames on a running session's keys."""

import argparse
import json

from bridge.session import DEFAULT_PORT, add_session_arguments
from tools.cli.arguments import positive_float, positive_int

HELP = "publish malformed and hostile frames on a running session's keys (a robustness test)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--prefix", default="upfc-hil/default", help="the run's prefix")
    parser.add_argument("--frames", type=positive_int, default=100_000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help="loopback port when no --listen/--connect is given")
    parser.add_argument("--wait-peer", type=positive_float, default=30.0,
                        help="seconds to wait for the run's first frames")
    add_session_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from bridge.session import options_from_args
    from tools.harness.hostile import attack

    session = options_from_args(args, default_connect=(f"tcp/127.0.0.1:{args.port}",))
    print(json.dumps(attack(args.prefix, session, args.frames, args.seed, args.wait_peer),
                     indent=2))
    return 0
