"""``upfc-hil run``: the emulator and the controller as two supervised processes.

The children get every flag they share with ``run`` from its parsed flags (``forward``), so a
flag added to ``emulator`` or ``controller`` and to ``run`` reaches the child unchanged."""

import argparse
import socket
from pathlib import Path

from bridge.security import add_security_arguments
from bridge.settings import PLANT_WITH_ADDON
from bridge.wire import ADDON_VARIANTS, WITHOUT_ADDON
from tools.cli import controller as controller_command
from tools.cli import emulator as emulator_command
from tools.cli.arguments import (
    PDC_DEFAULT,
    PDC_SCALE_DEFAULT,
    add_addon_arguments,
    add_ambient_arguments,
    add_case_argument,
    add_law_arguments,
    add_link_arguments,
    add_pdc_arguments,
    add_pmu_arguments,
    add_realtime_arguments,
    case_upfc,
    controller_setting,
    forward,
    non_negative_float,
    positive_float,
    scenario_of,
    setting_and_law,
    writable_dir,
)

HELP = "emulator and controller as two supervised processes"
FIRST_FLOOR_S = 5.0
"""How long a first real-time run on a machine measures the platform floor for."""
_SET_BY_RUN = ("scenario", "duration", "out", "mode", "controller", "viewer", "secure", "law",
               "floor_seconds")
"""Flags of ``run`` that ``tools.drivers.pair`` or ``child_flags`` give each child itself."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", help="I-A ... IV-G, textbook or a scenario file "
                        "(default I-A; with --case: flat or a scenario file of the case's "
                        "names)")
    add_case_argument(parser)
    parser.add_argument("--duration", type=positive_float, default=30.0)
    parser.add_argument("--out", type=Path, default=Path("runs/rt"))
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--floor-seconds", type=non_negative_float, default=FIRST_FLOOR_S,
                        metavar="S",
                        help="on a machine with no platform floor recorded, a real-time run "
                             "first measures one this long so that its verdict judges timing "
                             f"(default {FIRST_FLOOR_S:g}; 0: not; make bench records a "
                             "longer one)")
    add_realtime_arguments(parser, per_process=False)
    parser.add_argument("--controller", type=controller_setting, default="pi+st",
                        metavar="pi+st|pi+st-frozen|pi+st-fixed|pi+st-spec|pi+LAW|pi",
                        help="the add-on the controller runs (pi+st: the self-tuning one; "
                             "pi+LAW or pi with --law: a plug-in law)")
    add_addon_arguments(parser)
    add_law_arguments(parser)
    add_ambient_arguments(parser)
    add_link_arguments(parser)
    add_pmu_arguments(parser)
    add_pdc_arguments(parser)
    parser.add_argument("--udp-layout", type=Path, metavar="FILE.toml",
                        help="the pair speaks raw UDP datagrams of this layout (GTNET-SKT "
                             "style, on two free loopback ports) instead of Zenoh frames")
    add_security_arguments(parser, run_makes_credentials=True)
    parser.add_argument("--insecure", action="store_true",
                        help="no authentication: anyone on this host can then actuate the "
                             "plant (by default the run makes its own credentials)")
    live = parser.add_mutually_exclusive_group()
    live.add_argument("--spawn", action="store_true",
                      help="start a Rerun viewer (bound to 127.0.0.1) and stream both "
                           "processes' recordings to it live")
    live.add_argument("--viewer", metavar="URL",
                      help="stream both recordings to a running viewer at this gRPC URL")


def _child_parser(command) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(add_help=False)
    command.add_arguments(parser)
    return parser


def child_flags(args: argparse.Namespace, viewer: str | None) -> tuple[list[str], list[str]]:
    """(emulator flags, controller flags) beyond what ``tools.drivers.pair`` gives both."""
    from emulator.case import KUNDUR_UPFC

    both = []
    if viewer:
        both += ["--viewer", viewer]
    setting, law = setting_and_law(args.controller, args.law)
    if setting in WITHOUT_ADDON and law is None and args.law_file is None:
        raise ValueError(f"--controller {setting}: the controller process needs an add-on "
                         f"({', '.join(ADDON_VARIANTS)}) or a law (pi+LAW, --law)")
    on_a_case = args.case not in (None, KUNDUR_UPFC)
    if on_a_case and law is None and args.law_file is None:
        setting, law = _case_addon(args, setting)
    if on_a_case and args.pdc and args.pdc_signal == PDC_DEFAULT:
        _pdc_follows_the_signal(args)
    # a law is the add-on of pi: the plant takes its input as it takes pi+st's
    plant = setting if setting in ADDON_VARIANTS else PLANT_WITH_ADDON
    addon = ["--addon", setting] if setting in ADDON_VARIANTS else \
        ([] if law is None else ["--law", law])
    udp_emulator, udp_controller = _udp_ports(args)
    emulator = [*forward(args, _child_parser(emulator_command), _SET_BY_RUN), *both,
                "--controller", plant, *(["--cpu", "0"] if args.pin else []), *udp_emulator]
    controller = [*forward(args, _child_parser(controller_command), _SET_BY_RUN), *both,
                  *addon, *(["--cpu", "1"] if args.pin else []), *udp_controller]
    return emulator, controller


def _case_addon(args: argparse.Namespace, setting: str) -> tuple[str, str]:
    """(setting, law) of an add-on on a case: pi+st is the self-tuning add-on from no model
    (the ``st`` law: it commissions itself on the case's UPFC and signal); the other
    variants' models and profiles are the Kundur plant's."""
    from emulator.case import load_case

    if setting == "pi+st" and case_upfc(args, load_case(args.case)):
        return "pi", "st"
    raise ValueError(f"--case {args.case}: the controller process runs a law there (--law, "
                     "pi+LAW), or pi+st (the self-tuning add-on from no model) on a case's "
                     "UPFC (--upfc BRANCH); the other add-ons' models are the Kundur plant's")


def _pdc_follows_the_signal(args: argparse.Namespace) -> None:
    """On a case, the PDC reads the declared signal from the stream unless told otherwise:
    an angle or frequency signal as itself (scale 1), the UPFC line's power as its analog P
    (MW, the scale 0.01 as for P78)."""
    from emulator.case import load_case
    from emulator.signals import parse_signal

    case = load_case(args.case)
    upfc = case_upfc(args, case)
    signal = parse_signal(args.signal or (f"p:{upfc}" if upfc else "coi"), case)
    if signal.kind in ("angle", "f"):
        args.pdc_signal = f"{signal.kind}:" + "-".join(str(b) for b in signal.buses)
        if args.pdc_scale == PDC_SCALE_DEFAULT:
            args.pdc_scale = 1.0
    elif signal.kind == "p" and signal.branch == upfc:
        args.pdc_signal = "P"
    else:
        raise ValueError(f"--pdc on case {case.name}: its stream carries no {signal.text} "
                         "(the PDC reads angle:A-B, f:A, f:A-B or the UPFC line's P); give "
                         "--signal or --pdc-signal")


def _udp_ports(args: argparse.Namespace) -> tuple[list[str], list[str]]:
    """``--udp-layout``: each child listens on a free loopback port and sends to the
    other's (the layout itself is forwarded with the other flags)."""
    if getattr(args, "udp_layout", None) is None:
        return [], []
    plant, controller = (f"udp/127.0.0.1:{port}" for port in free_udp_ports(2))
    return (["--udp-listen", plant, "--udp-send", controller, "--udp-await-controller"],
            ["--udp-listen", controller, "--udp-send", plant])


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct free loopback UDP ports."""
    from tools.drivers.pair import free_ports

    return free_ports(n, socket.SOCK_DGRAM)


def run(args: argparse.Namespace) -> int:
    from bridge.floor import first_floor
    from tools.bench.floor import platform_floor
    from tools.drivers.pair import run_pair

    floor = None
    if args.mode == "realtime":
        floor = first_floor(args.floor_seconds, platform_floor,
                            lambda text: print(f"run: {text}", flush=True))
    viewer = args.viewer
    if args.spawn:
        from tools.recordings.view import spawn_viewer

        viewer = spawn_viewer()
    emulator, controller = child_flags(args, viewer)
    return run_pair(scenario_of(args), args.duration, writable_dir(args.out), args.mode,
                    emulator, controller, scheme="tls" if args.tls_dir else "tcp",
                    authentication=authentication(args), floor=floor)


def authentication(args: argparse.Namespace) -> str:
    """``run_pair``'s authentication for the flags: the run's own credentials unless given
    (``--secure``: from the environment; ``--credentials``) or refused (``--insecure``)."""
    given = args.secure or args.credentials is not None
    if args.insecure and (given or args.tls_dir):
        raise ValueError("--insecure contradicts --secure, --credentials and --tls-dir")
    return "none" if args.insecure else "given" if given else "run"
