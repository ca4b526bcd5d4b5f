"""The command line's contracts: every command registered and documented, options named as
their flags, and ``upfc-hil run`` passing its flags on to both children."""

import argparse
import dataclasses
import socket
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from controller.process import ControllerOptions
from emulator.process import EmulatorOptions
from tools.cli import COMMANDS, build_parser
from tools.cli import controller as controller_command
from tools.cli import emulator as emulator_command
from tools.cli.arguments import writable_dir
from tools.cli.run import child_flags
from tools.drivers.pair import free_ports

NOT_FLAGS = {"session", "max_catchup", "record_every"}
"""Option fields the command line sets itself or leaves at their defaults."""


def _parser_of(command) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    return parser


@pytest.mark.parametrize("name", [name for name, _ in COMMANDS])
def test_every_command_has_help(name, capsys):
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args([name, "--help"])
    assert done.value.code == 0
    assert "usage: upfc-hil" in capsys.readouterr().out


@pytest.mark.parametrize(("options", "command"), [(EmulatorOptions, emulator_command),
                                                  (ControllerOptions, controller_command)])
def test_every_option_is_named_as_its_flag(options, command):
    dests = {action.dest for action in _parser_of(command)._actions}
    fields = _flag_fields(options) - NOT_FLAGS
    assert fields <= dests, f"fields without a flag of that name: {sorted(fields - dests)}"


def _flag_fields(cls: type) -> set[str]:
    """The field names of an options dataclass, those of its ports' groups in their stead."""
    names = set()
    for f in dataclasses.fields(cls):
        group = isinstance(f.type, type) and dataclasses.is_dataclass(f.type)
        names |= _flag_fields(f.type) if group and f.name != "session" else {f.name}
    return names


def test_run_passes_every_shared_flag_to_the_children():
    args = build_parser().parse_args([
        "run", "--rt-priority", "80", "--pin", "--mlock", "--controller", "pi+st-fixed",
        "--ambient-seed", "3", "--ambient", "--no-probe", "--model-in", "m.json",
        "--model-out", "o.json", "--credentials", "c.json", "--viewer", "rerun+http://h:1",
        "--delay", "0.04", "--meas-delay-jitter", "0.01", "--loss", "0.01", "--meas-loss",
        "0.02", "--delay-seed", "5"])
    emulator_argv, controller_argv = child_flags(args, args.viewer)
    emulator = _parser_of(emulator_command).parse_args(emulator_argv)
    controller = _parser_of(controller_command).parse_args(controller_argv)
    assert (emulator.rt_priority, emulator.mlock, emulator.cpu) == (80, True, 0)
    assert (controller.rt_priority, controller.mlock, controller.cpu) == (80, True, 1)
    assert emulator.controller == controller.addon == "pi+st-fixed"
    assert (emulator.ambient, emulator.ambient_seed) == (True, 3)
    assert (controller.probe, str(controller.model_in), str(controller.model_out)) == (
        False, "m.json", "o.json")
    assert str(emulator.credentials) == str(controller.credentials) == "c.json"
    assert emulator.viewer == controller.viewer == "rerun+http://h:1"
    assert (emulator.delay, emulator.meas_delay_jitter, emulator.loss, emulator.meas_loss,
            emulator.delay_seed) == (0.04, 0.01, 0.01, 0.02, 5)


@pytest.mark.parametrize(("flags", "how"), [
    ([], "run"), (["--tls-dir", "pki"], "run"), (["--credentials", "c"], "given"),
    (["--secure"], "given"), (["--insecure"], "none")])
def test_run_authenticates_unless_told_otherwise(flags, how):
    from tools.cli.run import authentication

    assert authentication(build_parser().parse_args(["run", *flags])) == how


def test_insecure_contradicting_credentials_is_an_error():
    from tools.cli.run import authentication

    for given in (["--secure"], ["--credentials", "c"], ["--tls-dir", "pki"]):
        with pytest.raises(ValueError, match="--insecure contradicts"):
            authentication(build_parser().parse_args(["run", "--insecure", *given]))


def test_run_with_defaults_passes_only_the_setting():
    args = build_parser().parse_args(["run"])
    assert child_flags(args, None) == (["--controller", "pi+st"], ["--addon", "pi+st"])


def test_two_processes_checking_one_output_folder_at_once(tmp_path):
    """The emulator and the controller of a run check the same folder together: each probe is
    its own (a shared one, removed by the other, failed a CI run with ENOENT)."""
    def check() -> None:
        for _ in range(300):
            writable_dir(tmp_path)

    with ThreadPoolExecutor(2) as pool:
        for done in [pool.submit(check) for _ in range(2)]:
            done.result()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", [socket.SOCK_STREAM, socket.SOCK_DGRAM])
def test_free_ports_lie_outside_the_ephemeral_range(kind):
    """A port a child binds later is not one a connect() may take meanwhile."""
    low, high = (int(v) for v in
                 Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    ports = free_ports(4, kind)
    assert len(set(ports)) == 4
    for port in ports:
        assert not low <= port <= high
        with socket.socket(socket.AF_INET, kind) as sock:
            sock.bind(("127.0.0.1", port))


def test_the_pair_holds_blas_to_one_thread_unless_the_user_chose():
    from tools.drivers.pair import BLAS_THREAD_VARIABLES, single_threaded_blas

    env = single_threaded_blas({"PATH": "/bin", "OMP_NUM_THREADS": "2"})
    assert env["PATH"] == "/bin" and env["OMP_NUM_THREADS"] == "2"  # the user's choice stays
    assert all(env[name] == "1" for name in BLAS_THREAD_VARIABLES if name != "OMP_NUM_THREADS")
