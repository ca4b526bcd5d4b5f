"""What the command line's subcommands share: argument types, the flag groups several commands
take (each defined once), and the rebuilding of a child process's argv from parsed flags."""

import argparse
import dataclasses
import json
import math
import tempfile
from collections.abc import Iterable
from pathlib import Path

from bridge.security import add_security_arguments
from bridge.session import DEFAULT_PORT, SessionOptions, add_session_arguments
from bridge.settings import parse_setting
from bridge.wire import SAMPLE_TIME_S


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def positive_float(text: str) -> float:
    value = _finite_float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def non_negative_float(text: str) -> float:
    value = _finite_float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be zero or a positive finite number, got {text}")
    return value


def probability(text: str) -> float:
    value = _finite_float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must lie in [0, 1) (a fraction: 0.01 is 1 %), "
                                         f"got {text}")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("expected a JSON object such as '{\"rho_inf\": 0.99}'")
    return value


def writable_dir(path: Path) -> Path:
    """``path``, made; a clear exit when it cannot be written (before any work starts)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        # a probe of this process's own: the emulator and the controller of one run check
        # the same folder at once, and one removed the other's (ENOENT, a failed CI run)
        with tempfile.TemporaryFile(dir=path, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise SystemExit(
            f"upfc-hil: cannot write to output folder {path}: {exc.strerror}") from None
    return path


def add_addon_arguments(command: argparse.ArgumentParser) -> None:
    """The self-tuning add-on's switches (batch runs, the controller process, ``run``)."""
    command.add_argument("--no-probe", dest="probe", action="store_false",
                         help="pi+st never excites the plant: it waits for natural excitation "
                              "to identify it")
    command.add_argument("--model-in", type=Path, metavar="FILE",
                         help="start pi+st warm from this model (from --model-out)")
    command.add_argument("--model-out", type=Path, metavar="FILE",
                         help="write pi+st's model in service at the end of the run")


def add_law_arguments(command: argparse.ArgumentParser) -> None:
    """A plug-in damping law as the add-on (``controller.laws``): batch runs, the controller
    process, ``run``."""
    command.add_argument("--law", metavar="NAME|module:factory|path.py:factory",
                         help="a damping law instead of the add-on (built in: st; docs/GUIDE.md: "
                              "Bring your own law); with --controller pi, or as pi+LAW")
    command.add_argument("--law-param", action="append", metavar="KEY=VALUE",
                         help="a keyword argument of the law's factory (repeat; the value is "
                              "read as TOML: 1.5, true, \"text\", [1, 2])")
    command.add_argument("--law-file", type=Path, metavar="FILE.toml",
                         help="law = \"...\" and a [params] table (--law-param on top)")


PMU_AUTH_NOTE = ("IEEE C37.118 has no authentication: whoever reaches the port reads the "
                 "stream and turns it on or off (keep it on loopback or a closed network)")


def add_pmu_arguments(command: argparse.ArgumentParser) -> None:
    """The emulator's IEEE C37.118.2 PMU server (``emulator.pmu``): emulator, run."""
    command.add_argument("--pmu", nargs="?", const="tcp/127.0.0.1:4712",
                         metavar="tcp/HOST:PORT",
                         help="serve the plant's phasors as an IEEE C37.118.2-2011 PMU "
                              "(alone: tcp/127.0.0.1:4712; off by default). " + PMU_AUTH_NOTE)
    command.add_argument("--pmu-rate", type=int, choices=(10, 25, 50), default=50,
                         help="data frames per second (50)")
    command.add_argument("--pmu-idcode", type=int, default=1,
                         help="the stream's IDCODE (1; its PMU blocks take the next ones: "
                              "the Kundur plant's two, a case's one per station)")
    command.add_argument("--pmu-epoch", type=float, metavar="UNIX_S",
                         help="the timestamp of plant time 0 (default: the UTC instant the "
                              "run starts)")


PDC_DEFAULT = "P78"
PDC_SCALE_DEFAULT = 0.01


def add_pdc_arguments(command: argparse.ArgumentParser) -> None:
    """The controller's PDC input (``controller.pdc``): controller, run."""
    command.add_argument("--pdc", metavar="tcp/HOST:PORT",
                         help="sample on the data frames of an IEEE C37.118.2 PMU/PDC "
                              "instead of the emulator's measurement frames. "
                              + PMU_AUTH_NOTE)
    command.add_argument("--pdc-signal", default=PDC_DEFAULT, metavar="NAME",
                         help="the add-on's input: an analog or phasor channel (its "
                              "magnitude), STATION/FREQ, STATION/ROCOF, or a case's declared "
                              "signal from its stations, buses by number: angle:A-B (rad), "
                              "f:A, f:A-B (pu of 60 Hz) (P78; run --case: the case's "
                              "--signal, its UPFC line's as P)")
    command.add_argument("--pdc-scale", type=float, default=PDC_SCALE_DEFAULT,
                         help="the input is (signal - its first value) x this (0.01: MW to "
                              "pu on 100 MVA; angle: and f: signals want 1)")
    command.add_argument("--pdc-applied", default="UADD", metavar="NAME",
                         help="the channel of the add-on input the plant applied (UADD; when "
                              "the stream has none, the law's own last output)")
    command.add_argument("--pdc-idcode", type=int, default=1,
                         help="the stream's IDCODE the commands go to (1)")


def add_udp_arguments(command: argparse.ArgumentParser, role: str) -> None:
    """Raw UDP I/O in the GTNET-SKT style (``bridge.udp_link``): emulator, controller."""
    what = ("send the measurements and take the add-on input" if role == "emulator"
            else "take the measurements and send the control")
    command.add_argument("--udp-layout", type=Path, metavar="FILE.toml",
                         help=f"{what} as raw UDP datagrams of this layout (one a sample, "
                              f"big-endian 4-byte values: scenarios/udp/gtnet-skt.toml), "
                              f"instead of Zenoh frames; off by default. Raw UDP has no "
                              f"authentication: keep it on loopback or a closed network")
    command.add_argument("--udp-listen", metavar="udp/HOST:PORT",
                         help="where this process receives its datagrams")
    command.add_argument("--udp-send", metavar="udp/HOST:PORT",
                         help="where this process sends its datagrams")
    if role == "emulator":
        command.add_argument("--udp-await-controller", action="store_true",
                             help="still wait for an upfc-hil controller's token before "
                                  "starting (run sets it; a bench's UDP peer has none)")


def setting_and_law(controller: str, law: str | None) -> tuple[str, str | None]:
    """``--controller pi+LAW`` (LAW not an add-on) is ``--controller pi --law LAW``; a law
    is the add-on of ``pi`` only."""
    named = parse_setting(controller, warm=False).law
    if named is not None:
        if law is not None and law != named:
            raise ValueError(f"--controller {controller} and --law {law} name two laws")
        return "pi", named
    if law is not None and controller != "pi":
        raise ValueError(f"--law runs as the add-on of --controller pi (or pi+LAW), not of "
                         f"--controller {controller}")
    return controller, law


def controller_setting(text: str) -> str:
    """An argparse type: none, pi, pi-soft, an add-on variant, or pi+LAW
    (``bridge.settings``)."""
    try:
        return parse_setting(text, warm=False).name
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_ambient_arguments(command: argparse.ArgumentParser) -> None:
    command.add_argument("--ambient", action="store_true",
                         help="ambient excitation on: seeded load fluctuations at buses 7 and "
                              "9 (the scenario file's \"ambient\", or the defaults)")
    command.add_argument("--ambient-seed", type=int, metavar="N",
                         help="seed of the ambient excitation (implies --ambient)")


def add_plant_model_arguments(command: argparse.ArgumentParser) -> None:
    """Model choices of the two-area plant (batch runs and the modal analysis)."""
    command.add_argument("--loads", choices=("impedance", "current-p"), default="impedance",
                         help="constant impedance (default, the paper's) or constant-current "
                              "P with constant-impedance Q (the textbook's)")
    command.add_argument("--saturation", action="store_true",
                         help="the textbook's exponential d-axis saturation")


def add_link_arguments(command: argparse.ArgumentParser) -> None:
    """The impairments of the control and measurement paths (``bridge.delay.DelayOptions``):
    the emulator's, which ``run`` forwards, and the batch run's, alike."""
    command.add_argument("--delay", type=float, default=0.0, metavar="S",
                         help="added transport delay of each control, plant seconds (0)")
    command.add_argument("--delay-jitter", type=float, default=0.0, metavar="S",
                         help="plus a seeded random extra delay of up to S seconds (0)")
    command.add_argument("--meas-delay", type=float, default=0.0, metavar="S",
                         help="added transport delay of each published measurement (0)")
    command.add_argument("--meas-delay-jitter", type=float, default=0.0, metavar="S")
    command.add_argument("--loss", type=probability, default=0.0, metavar="P",
                         help="share of the controls lost on their way, seeded (0; 0.01 is "
                              "1 %%): the plant holds the previous one")
    command.add_argument("--meas-loss", type=probability, default=0.0, metavar="P",
                         help="share of the measurements lost on their way, seeded (0): the "
                              "controller gets the last one that arrived again")
    command.add_argument("--delay-seed", type=int, default=1,
                         help="seed of both paths' jitter and loss (1)")


def add_realtime_arguments(command: argparse.ArgumentParser, per_process: bool) -> None:
    """Scheduling of a paced process; ``run`` passes them to both children (``--pin`` instead
    of ``--cpu``)."""
    command.add_argument("--rt-priority", type=int, metavar="P",
                         help="SCHED_FIFO priority (root); warns when refused")
    if per_process:
        command.add_argument("--cpu", type=int, help="pin to this CPU")
    else:
        command.add_argument("--pin", action="store_true",
                             help="emulator on CPU 0, controller on 1")
    command.add_argument("--mlock", action="store_true", help="mlockall")


def add_process_arguments(command: argparse.ArgumentParser) -> None:
    """What the emulator and controller processes both take."""
    command.add_argument("--out", type=Path, default=Path("runs/rt"), help="run folder")
    command.add_argument("--prefix", default="upfc-hil/default",
                         help="key-expression prefix naming the run")
    command.add_argument("--run-id", default="default",
                         help="Rerun recording id shared by both processes")
    command.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    command.add_argument("--port", type=int, default=DEFAULT_PORT,
                         help="loopback port when no --listen/--connect is given")
    command.add_argument("--wait-peer", type=positive_float, default=20.0,
                         help="seconds to wait for the other process (20)")
    add_realtime_arguments(command, per_process=True)
    command.add_argument("--viewer", metavar="URL",
                         help="also stream the recording to a live Rerun viewer, e.g. "
                              "rerun+http://127.0.0.1:9876/proxy")
    add_session_arguments(command)
    add_security_arguments(command)


def add_ts_argument(command: argparse.ArgumentParser) -> None:
    command.add_argument("--ts", type=positive_float, default=SAMPLE_TIME_S,
                         help=f"sample time ({SAMPLE_TIME_S:g} s, the wire contract's)")


def forward(args: argparse.Namespace, child: argparse.ArgumentParser,
            skip: Iterable[str] = ()) -> list[str]:
    """The argv that gives ``child`` the values of ``args`` it also takes (by dest), for the
    flags that differ from the child's defaults: a flag added to both parsers is passed on
    without a third edit."""
    skip = set(skip)
    argv: list[str] = []
    for action in child._actions:
        if not action.option_strings or action.dest in skip or not hasattr(args, action.dest):
            continue
        value = getattr(args, action.dest)
        if value is None or value == action.default:
            continue
        flag = next((s for s in action.option_strings if s.startswith("--")),
                    action.option_strings[0])
        if action.nargs == 0:  # store_true / store_false: the flag alone
            argv.append(flag)
        else:  # a repeatable flag once per value
            for item in value if isinstance(value, list) else [value]:
                argv += [flag, str(item)]
    return argv


def options_from(args: argparse.Namespace, cls: type, **given: object):
    """An options dataclass from the parsed flags, field by field (its fields are named as
    the flags; a field that is an options dataclass itself, one port's group, is built the
    same way), with ``given`` for what is not a flag (the session, a checked folder)."""
    values = {}
    for f in dataclasses.fields(cls):
        if f.name in given:
            continue
        if isinstance(f.type, type) and dataclasses.is_dataclass(f.type):
            values[f.name] = options_from(args, f.type)
        elif hasattr(args, f.name):
            values[f.name] = getattr(args, f.name)
    return cls(**{**values, **given})


def secured_session(args: argparse.Namespace, role: str, listen: bool) -> SessionOptions:
    """The process's SessionOptions, with authentication / TLS when asked for."""
    from bridge.security import security_from_args
    from bridge.session import options_from_args

    security = security_from_args(args, role, args.prefix)
    endpoint = (f"{'tls' if args.tls_dir else 'tcp'}/127.0.0.1:{args.port}",)
    options = (options_from_args(args, default_listen=endpoint) if listen
               else options_from_args(args, default_connect=endpoint))
    return dataclasses.replace(options, security=security)


def add_case_argument(parser: argparse.ArgumentParser) -> None:
    """``--case``, ``--upfc`` and ``--signal``: the plant a run paces (``--scenario`` then
    names ``flat`` or a scenario file of the case's own buses and branches), the branch its
    UPFC sits on and the controller's input."""
    parser.add_argument("--case", metavar="CASE",
                        help="a shipped case (upfc-hil case list) or a case file: its machines "
                             "from the model library, with a UPFC if --upfc or the case file "
                             "puts one on a branch (else the control over the wire is held "
                             "and recorded); default kundur-upfc, the Kundur plant with its "
                             "UPFC")
    add_upfc_arguments(parser)


def add_upfc_arguments(parser: argparse.ArgumentParser, signal: bool = True) -> None:
    """``--upfc BRANCH`` and (``signal``: for a command with a controller's input)
    ``--signal NAME`` on a case (``emulator.signals``)."""
    parser.add_argument("--upfc", metavar="BRANCH",
                        help="with --case: put the UPFC on this branch (its series converter "
                             "at the from end; default: the case file's upfc_branch): Table "
                             "IV's UPFC rated to the branch's flow")
    if not signal:
        return
    parser.add_argument("--signal", metavar="NAME",
                        help="with --case: the controller's input, coi, p:BRANCH, "
                             "angle:BUS-BUS, f:BUS or f:BUS-BUS (default: p of the UPFC's "
                             "branch, or coi without a UPFC)")


def case_upfc(args: argparse.Namespace, case) -> str:
    """The branch the UPFC sits on for a run on ``case``: --upfc, else the case file's."""
    return args.upfc or case.upfc_branch


def refuse_upfc_flags(args: argparse.Namespace) -> None:
    """--upfc and --signal name a case's branch and buses: the Kundur plant's are fixed."""
    for flag in ("upfc", "signal"):
        if getattr(args, flag, None):
            raise ValueError(f"--{flag} takes --case CASE: the Kundur plant's UPFC is on "
                             "L7_8a and its add-on's input is P78")


def scenario_of(args: argparse.Namespace) -> str:
    """The scenario flag, or its default: I-A on the Kundur plant, flat on another case."""
    from emulator.case import KUNDUR_UPFC
    from emulator.case_plant import FLAT

    if args.scenario is not None:
        return args.scenario
    return "I-A" if args.case in (None, KUNDUR_UPFC) else FLAT

