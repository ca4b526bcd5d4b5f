"""``upfc-hil modes``: the electromechanical modes of the linearised plant."""

import argparse
import json

from bridge.wire import WITHOUT_ADDON
from tools.cli.arguments import (
    add_plant_model_arguments,
    add_upfc_arguments,
    case_upfc,
    refuse_upfc_flags,
)

HELP = "electromechanical modes of the linearised plant"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("condition", nargs="?",
                        help="textbook, I, II, III or IV (the Kundur plant with its UPFC)")
    parser.add_argument("--case", metavar="CASE",
                        help="a shipped case (upfc-hil case list) or a case file instead: its "
                             "machines, exciters and governors from the model library (default "
                             "kundur-upfc: the plant of the condition given)")
    add_upfc_arguments(parser, signal=False)
    parser.add_argument("--controller", choices=WITHOUT_ADDON, default="pi",
                        help="none, pi (Table IV's gains) or pi-soft (the earlier gains)")
    parser.add_argument("--json", action="store_true", help="print the modes as JSON")
    add_plant_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from emulator.case import KUNDUR_UPFC

    if args.case is not None and args.case != KUNDUR_UPFC:
        return _case_modes(args)
    refuse_upfc_flags(args)
    if args.condition is None:
        raise ValueError("modes: give a condition (textbook, I-IV) or --case CASE")
    from emulator.modes import electromechanical_modes, jacobian
    from emulator.scenarios import CONDITIONS
    from emulator.two_area import MachineModel, TwoAreaPlant

    options = {"machine": MachineModel(saturation=args.saturation), "load_model": args.loads}
    controller = args.controller
    if args.condition == "textbook":
        plant = TwoAreaPlant(None, "none", **options)
        controller = "none (no UPFC)"
    elif args.condition in CONDITIONS:
        plant = TwoAreaPlant(CONDITIONS[args.condition], controller, **options)
    else:
        raise ValueError(f"unknown condition {args.condition!r}: use textbook or one of "
                         f"{', '.join(CONDITIONS)}")
    names = [g.name for g in plant.network.generators]
    modes = electromechanical_modes(jacobian(plant.f, plant.x0), names)
    if args.json:
        print(json.dumps({"condition": args.condition, "controller": controller,
                          "modes": [m.as_dict() for m in modes]}, indent=2))
        return 0
    _print(f"electromechanical modes, {args.condition}, controller {controller}", modes)
    return 0


def _case_modes(args: argparse.Namespace) -> int:
    from emulator.case import load_case
    from emulator.grid import GridPlant

    if args.condition is not None:
        raise ValueError("modes: give a condition or --case, not both")
    case = load_case(args.case)
    upfc = case_upfc(args, case)
    if args.controller == "pi-soft" or (args.controller != "pi" and not upfc):
        raise ValueError(f"modes --case: --controller {args.controller} sets a UPFC's PI "
                         "loops (none or pi, with --upfc BRANCH)")
    plant = GridPlant.from_case(case, upfc, controls_on=args.controller == "pi")
    modes = plant.modes()
    device = f", UPFC on {upfc} under {args.controller}" if upfc else ""
    if args.json:
        print(json.dumps({"case": plant.case.name, "machines": plant.units,
                          "upfc": upfc or None, "controller": args.controller if upfc else None,
                          "modes": [m.as_dict() for m in modes]}, indent=2))
        return 0
    _print(f"electromechanical modes of {plant.case.name}{device} ({len(plant.units)} "
           f"machines, {plant.x0.size} states)", modes)
    return 0


def _print(title: str, modes: list) -> None:
    print(title)
    print(f"  {'freq (Hz)':>9}  {'damping (%)':>11}  participants")
    for m in modes:
        print(f"  {m.freq_hz:9.3f}  {100 * m.damping_ratio:11.2f}  {', '.join(m.participants)}")
