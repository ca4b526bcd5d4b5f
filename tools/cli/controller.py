"""``upfc-hil controller``: the controller process on its own (``upfc-hil run`` starts both)."""

import argparse

from bridge.wire import ADDON_VARIANTS
from tools.cli.arguments import (
    add_addon_arguments,
    add_law_arguments,
    add_pdc_arguments,
    add_process_arguments,
    add_ts_argument,
    add_udp_arguments,
    options_from,
    positive_float,
    secured_session,
    writable_dir,
)

HELP = "the self-tuning controller (or a plug-in law) on its clock"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_ts_argument(parser)
    parser.add_argument("--deadline", type=positive_float, default=0.002,
                        help="publish within this long of the wake-up deadline")
    parser.add_argument("--duration", type=positive_float,
                        help="stop after this long (default: when the emulator stops)")
    parser.add_argument("--addon", choices=ADDON_VARIANTS, default="pi+st",
                        help="the two-area plant's add-on (pi+st: the self-tuning one)")
    parser.add_argument("--alpha-min", type=float, help="override the plant profile")
    parser.add_argument("--u-limit", type=positive_float, help="override the profile")
    add_addon_arguments(parser)
    add_law_arguments(parser)
    add_pdc_arguments(parser)
    add_udp_arguments(parser, "controller")
    add_process_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from controller.process import ControllerOptions, ControllerProcess

    options = options_from(args, ControllerOptions, out=writable_dir(args.out),
                           session=secured_session(args, "controller", listen=False))
    return ControllerProcess(options).run()
