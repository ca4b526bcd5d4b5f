"""Authenticated actuation (bridge/security.py): only the controller's controls reach the
emulator, over TCP and over TLS, and credentials fail loudly without showing a secret.

Each role is a plain Zenoh session configured exactly as its process would be (the options'
config, then ``Security.open``); rogues run whatever configuration they like, with no access
control of their own, so every refusal seen here is the emulator's (or the controller's)."""

import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import zenoh

from bridge.run_folder import read_trajectory
from bridge.security import (
    Credentials,
    Security,
    SecurityError,
    TlsFiles,
    add_security_arguments,
    env_password,
    ephemeral_credentials,
    load_credentials,
    make_certificates,
    private_runtime_dir,
    security_from_args,
    tls_files,
    write_credentials,
)
from bridge.session import SessionOptions
from bridge.wire import HEADER, Keys, encode_ctrl, encode_meas
from emulator.scenarios import builtin
from tools.drivers.batch import simulate
from tools.drivers.pair import child_commands, free_port

PREFIX = "upfc-hil/secure-test"
KEYS = Keys(PREFIX)
LINK_S = 10.0
"""Bound on waiting for a link that should come up (a 2-core machine shared with others)."""
REFUSED_S = 1.5
"""How long a link that must not come up is given to come up anyway."""


class Inbox:
    """Counts samples on a key (callback only appends: never blocks, never calls Zenoh)."""

    def __init__(self, session: zenoh.Session, key: str, liveliness: bool = False) -> None:
        self.payloads: list[bytes] = []
        self.event = threading.Event()
        if liveliness:
            self.sub = session.liveliness().declare_subscriber(key, self._on, history=True)
        else:
            self.sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        self.payloads.append(sample.payload.to_bytes())
        self.event.set()


def _wait(predicate: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def _linked(session: zenoh.Session, timeout: float) -> bool:
    return _wait(lambda: bool(list(session.info.peers_zid())), timeout)


def _role(security: Security, listen: tuple[str, ...] = (),
          connect: tuple[str, ...] = ()) -> zenoh.Session:
    """A session opened the way the process would open it."""
    options = SessionOptions(listen=listen, connect=connect)
    security.check_topology(options.mode, options.listen, options.connect)
    return security.open(options.config())


def _rogue(connect: str, user: str | None = None, password: str | None = None,
           tls: TlsFiles | None = None, listen: tuple[str, ...] = (),
           dictionary: Path | None = None) -> zenoh.Session:
    """A session with (possibly stolen) credentials and no access control of its own."""
    config = SessionOptions(listen=listen, connect=(connect,) if connect else ()).config()
    if user is not None:
        usrpwd = {"user": user, "password": password}
        if dictionary is not None:
            usrpwd["dictionary_file"] = str(dictionary)
        config.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    if tls is not None:
        config.insert_json5("transport/link/tls", json.dumps({
            "root_ca_certificate": str(tls.ca), "enable_mtls": True,
            "connect_certificate": str(tls.certificate),
            "connect_private_key": str(tls.private_key),
            "listen_certificate": str(tls.certificate),
            "listen_private_key": str(tls.private_key)}))
    return zenoh.open(config)


@pytest.fixture
def credentials(tmp_path) -> Credentials:
    return load_credentials(write_credentials(tmp_path / "credentials"))


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> dict[str, dict[str, TlsFiles]]:
    """Two independent certificate sets: ``good`` and a stranger's ``other``."""
    base = tmp_path_factory.mktemp("pki")
    return {name: make_certificates(base / name) for name in ("good", "other")}


def _put_all(session: zenoh.Session, key: str, payload: bytes, count: int = 20) -> None:
    for _ in range(count):
        session.put(key, payload)


def test_only_the_controller_actuates(credentials):
    """Over TCP: no credentials, a wrong password or the emulator's own credentials never get
    a link; the observer's get one but its controls and a forged controller token are
    dropped by the emulator; the controller's controls all arrive, the measurements too."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    pw = credentials.passwords
    with _role(Security("emulator", PREFIX, credentials), listen=(endpoint,)) as emulator:
        controls = Inbox(emulator, KEYS.ctrl)
        tokens = Inbox(emulator, KEYS.alive("controller"), liveliness=True)
        refused = [_rogue(endpoint),
                   _rogue(endpoint, "controller", "not-the-password"),
                   _rogue(endpoint, "emulator", pw["emulator"])]
        observer = _rogue(endpoint, "observer", pw["observer"])
        try:
            assert _linked(observer, LINK_S)
            watched = Inbox(observer, KEYS.meas)
            forged = observer.liveliness().declare_token(KEYS.alive("controller"))
            for rogue in refused:
                _put_all(rogue, KEYS.ctrl, b"rogue")
            _put_all(observer, KEYS.ctrl, b"observer")
            with _role(Security("controller", PREFIX, credentials),
                       connect=(endpoint,)) as controller:
                measurements = Inbox(controller, KEYS.meas)
                token = controller.liveliness().declare_token(KEYS.alive("controller"))
                assert _linked(controller, LINK_S)
                assert tokens.event.wait(LINK_S)  # the controller's own token
                time.sleep(0.3)  # its subscriber declaration reaches the emulator
                _put_all(controller, KEYS.ctrl, b"controller")
                _put_all(emulator, KEYS.meas, b"meas")
                assert _wait(lambda: len(controls.payloads) >= 20
                             and len(measurements.payloads) >= 20, LINK_S)
                token.undeclare()
                assert _wait(lambda: len(tokens.payloads) >= 2, LINK_S)
            forged.undeclare()
            assert all(not list(r.info.peers_zid()) for r in refused)
            assert controls.payloads == [b"controller"] * 20
            assert measurements.payloads == [b"meas"] * 20
            assert watched.payloads == [b"meas"] * 20  # read-only access works
            assert len(tokens.payloads) == 2  # the controller's token, put then deleted
        finally:
            for session in (*refused, observer):
                session.close()


def test_access_control_holds_even_for_an_accepted_emulator_identity(credentials):
    """Defence in depth: an emulator that did accept its own identity (a shared dictionary)
    still applies no control from it, nor any delete on the control key."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    security = Security("emulator", PREFIX, credentials,
                        accepts=("controller", "observer", "emulator"))
    with _role(security, listen=(endpoint,)) as emulator:
        controls = Inbox(emulator, KEYS.ctrl)
        rogue = _rogue(endpoint, "emulator", credentials.passwords["emulator"])
        try:
            assert _linked(rogue, LINK_S)
            time.sleep(0.3)
            _put_all(rogue, KEYS.ctrl, b"rogue")
            rogue.delete(KEYS.ctrl)
            time.sleep(REFUSED_S)
        finally:
            rogue.close()
        assert controls.payloads == []


@pytest.mark.parametrize(("subject", "delivered"), [("emulator", 0), ("anyone", 20)])
def test_a_user_name_is_known_only_to_the_accepting_side(credentials, subject, delivered):
    """Zenoh behaviour the design rests on: an allow rule by user name never matches on the
    side that opened the link (so without TLS the controller cannot tell who it reached,
    and the emulator must be the one that listens); the same rule for anyone does."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rule = {"id": "r", "permission": "allow", "messages": ["put"], "flows": ["ingress"],
            "key_exprs": [KEYS.meas]}
    acl = {"enabled": True, "default_permission": "deny",
           "rules": [rule, {"id": "decl", "permission": "allow",
                            "messages": ["declare_subscriber"], "key_exprs": [KEYS.meas]}],
           "subjects": [{"id": "anyone"}, {"id": "emulator", "usernames": ["emulator"]}],
           "policies": [{"rules": ["r"], "subjects": [subject]},
                        {"rules": ["decl"], "subjects": ["anyone"]}]}
    with _role(Security("emulator", PREFIX, credentials), listen=(endpoint,)) as emulator:
        config = SessionOptions(connect=(endpoint,)).config()
        config.insert_json5("transport/auth/usrpwd", json.dumps(
            {"user": "controller", "password": credentials.passwords["controller"]}))
        config.insert_json5("access_control", json.dumps(acl))
        with zenoh.open(config) as opener:
            inbox = Inbox(opener, KEYS.meas)
            assert _linked(opener, LINK_S)
            time.sleep(0.3)
            _put_all(emulator, KEYS.meas, b"meas")
            time.sleep(REFUSED_S / 2)
            assert len(inbox.payloads) == delivered


def test_tls_on_loopback(credentials, pki, tmp_path):
    """Mutual TLS with the generated certificates: the pair exchange both ways; a stranger's
    CA, no client certificate, or the wrong role's certificate get nothing through - and the
    controller, though it opened the link, refuses measurements from a non-emulator."""
    good, other = pki["good"], pki["other"]
    endpoint = f"tls/127.0.0.1:{free_port()}"
    pw = credentials.passwords
    emulator_sec = Security("emulator", PREFIX, credentials, good["emulator"])
    with _role(emulator_sec, listen=(endpoint,)) as emulator:
        controls = Inbox(emulator, KEYS.ctrl)
        config = SessionOptions(connect=(endpoint,)).config()  # the CA, no certificate
        config.insert_json5("transport/link/tls", json.dumps(
            {"root_ca_certificate": str(good["controller"].ca)}))
        config.insert_json5("transport/auth/usrpwd",
                            json.dumps({"user": "controller", "password": pw["controller"]}))
        refused = [_rogue(endpoint, "controller", pw["controller"], other["controller"]),
                   zenoh.open(config)]
        # the controller's password with the observer's certificate: a link, no actuation
        wrong_cert = _rogue(endpoint, "controller", pw["controller"], good["observer"])
        try:
            assert _linked(wrong_cert, LINK_S)
            time.sleep(0.3)
            for rogue in (*refused, wrong_cert):
                _put_all(rogue, KEYS.ctrl, b"rogue")
            controller_sec = Security("controller", PREFIX, credentials, good["controller"])
            with _role(controller_sec, connect=(endpoint,)) as controller:
                measurements = Inbox(controller, KEYS.meas)
                assert _linked(controller, LINK_S)
                time.sleep(0.3)
                _put_all(controller, KEYS.ctrl, b"controller")
                _put_all(emulator, KEYS.meas, b"meas")
                assert _wait(lambda: len(controls.payloads) >= 20
                             and len(measurements.payloads) >= 20, LINK_S)
            assert all(not list(r.info.peers_zid()) for r in refused)
            assert controls.payloads == [b"controller"] * 20
            assert measurements.payloads == [b"meas"] * 20
        finally:
            for session in (*refused, wrong_cert):
                session.close()
    # an impostor listening where the controller connects: valid CA, wrong common name, and
    # it even knows the controller's password (so it accepts the controller's link)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    dictionary = tmp_path / "impostor-users.txt"
    dictionary.write_text(f"controller:{pw['controller']}\n")
    with _rogue("", "observer", pw["observer"], good["observer"], listen=(endpoint,),
                dictionary=dictionary) as rogue, \
            _role(Security("controller", PREFIX, credentials, good["controller"]),
                  connect=(endpoint,)) as controller:
        measurements = Inbox(controller, KEYS.meas)
        assert _linked(controller, LINK_S)
        time.sleep(0.3)
        _put_all(rogue, KEYS.meas, b"forged")
        time.sleep(REFUSED_S / 2)
        assert measurements.payloads == []


def test_certificates_are_private_and_named(pki, tmp_path):
    files = pki["good"]
    folder = files["emulator"].ca.parent
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["ca.pem"] + [f"{r}{e}" for r in files for e in (".pem", ".key")])  # no CA key
    assert folder.stat().st_mode & 0o777 == 0o700
    for role, tls in files.items():
        assert tls.private_key.stat().st_mode & 0o777 == 0o600
        text = subprocess.run(["openssl", "x509", "-in", str(tls.certificate), "-noout",
                               "-subject", "-ext", "subjectAltName"], capture_output=True,
                              text=True, check=True, timeout=30).stdout
        assert f"upfc-hil-{role}" in text and "127.0.0.1" in text and "localhost" in text
    with pytest.raises(SecurityError, match="already holds"):
        make_certificates(folder)
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("ca.pem", "controller.pem", "controller.key"):
        (copy / name).write_bytes((folder / name).read_bytes())
    (copy / "controller.key").chmod(0o644)
    with pytest.raises(SecurityError, match="chmod 600"):
        tls_files(copy, "controller")
    with pytest.raises(SecurityError, match="missing"):
        tls_files(copy, "emulator")


def test_credential_errors_are_clear_and_never_show_a_secret(tmp_path):
    secret = "s3cret-password-42"
    path = tmp_path / "credentials"
    path.write_text(f"emulator:{secret}\ncontroller:{secret}x\n")
    path.chmod(0o644)
    with pytest.raises(SecurityError, match="chmod 600") as caught:
        load_credentials(path)
    assert secret not in str(caught.value) and "0644" in str(caught.value)
    path.chmod(0o600)
    creds = load_credentials(path)
    security = Security("emulator", PREFIX, creds)
    assert secret not in repr(creds) and secret not in repr(security)
    assert secret not in json.dumps(security.redacted_keys())
    with pytest.raises(SecurityError, match="observer") as caught:
        creds.password("observer")
    assert secret not in str(caught.value)

    path.write_text(f"emulator:{secret}\n{secret}\n")  # a line that is only a password
    with pytest.raises(SecurityError, match="line 2") as caught:
        load_credentials(path)
    assert secret not in str(caught.value)
    path.write_text(f"{secret}:emulator\n")  # swapped
    with pytest.raises(SecurityError, match="unknown identity") as caught:
        load_credentials(path)
    assert secret not in str(caught.value)
    path.write_text(json.dumps({"controller": "short"}))
    with pytest.raises(SecurityError, match="shorter"):
        load_credentials(path)

    with pytest.raises(SecurityError, match=env_password("controller")):
        load_credentials(environ={})
    only_mine = {env_password("emulator"): secret}
    with pytest.raises(SecurityError, match=env_password("controller")) as caught:
        Security("emulator", PREFIX, load_credentials(environ=only_mine))
    assert secret not in str(caught.value)
    assert load_credentials(environ={env_password("controller"): secret}
                            ).password("controller") == secret
    path.write_text(json.dumps({"controller": secret}))
    from_env_file = load_credentials(environ={"UPFC_HIL_CREDENTIALS": str(path)})
    assert from_env_file.password("controller") == secret
    with pytest.raises(SecurityError, match="exists"):
        write_credentials(path)
    with pytest.raises(SecurityError, match="wildcards"):
        Security("controller", "upfc-hil/*", creds)


def test_the_dictionary_lives_only_while_the_session_opens(credentials, monkeypatch):
    """Zenoh reads the dictionary once: it is a 0600 file during open and gone after, also
    when the open fails (and the failure does not quote the password)."""
    security = Security("emulator", PREFIX, credentials)
    seen: dict[str, int] = {}
    real_open = zenoh.open

    def spy(config: zenoh.Config) -> zenoh.Session:
        path = Path(json.loads(config.get_json("transport/auth/usrpwd/dictionary_file")))
        seen["mode"] = path.stat().st_mode & 0o777
        seen["lines"] = len(path.read_text().splitlines())
        spy.path = path
        return real_open(config)

    monkeypatch.setattr(zenoh, "open", spy)
    with security.open(SessionOptions(listen=(f"tcp/127.0.0.1:{free_port()}",)).config()):
        assert not spy.path.exists()
    assert seen == {"mode": 0o600, "lines": 2}  # the controller and the observer
    taken = (f"tcp/127.0.0.1:{free_port()}",)
    with real_open(SessionOptions(listen=taken).config()), \
            pytest.raises(SecurityError) as caught:  # the port is taken
        security.open(SessionOptions(listen=taken).config())
    assert not spy.path.exists()
    assert all(p not in str(caught.value) for p in credentials.passwords.values())


def test_topology_and_command_line(credentials, tmp_path):
    emulator = Security("emulator", PREFIX, credentials)
    with pytest.raises(SecurityError, match="must listen"):
        emulator.check_topology("peer", (), ("tcp/127.0.0.1:7447",))
    with pytest.raises(SecurityError, match="peer mode"):
        emulator.check_topology("client", ("tcp/127.0.0.1:7447",), ())
    with pytest.raises(SecurityError, match="must connect"):
        Security("controller", PREFIX, credentials).check_topology(
            "peer", ("tcp/127.0.0.1:1",), ("tcp/127.0.0.1:2",))
    import argparse

    parser = argparse.ArgumentParser()
    add_security_arguments(parser)
    assert security_from_args(parser.parse_args([]), "controller", PREFIX) is None
    path = tmp_path / "creds"
    path.write_text(f"controller:{credentials.passwords['controller']}\n")
    path.chmod(0o600)
    security = security_from_args(parser.parse_args(["--credentials", str(path)]),
                                  "controller", PREFIX)
    assert security is not None and security.tls is None and security.accepted == ()


# ---------------------------------------------------------------------------------------
# the real processes, secured through the command line


def test_lockstep_run_applies_no_rogue_control(credentials, tmp_path):
    """Both processes with authentication and access control; a rogue with the observer's
    password answers every measurement it sees with a well-formed control (and the emulator
    key without one, and no key at all, are refused a link). None arrives: the emulator
    counts no rejected frame and its trajectory is the clean batch run's, bit for bit."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run_id = "secure"
    prefix = f"upfc-hil/{run_id}"
    keys = Keys(prefix)
    secure = ["--credentials", str(tmp_path / "credentials")]  # the fixture's file
    out = tmp_path / "run"
    emulator_cmd, controller_cmd = child_commands("I-A", 6.0, out, "lockstep", run_id, port,
                                                  secure, secure)
    procs = [subprocess.Popen(emulator_cmd, stdout=subprocess.DEVNULL)]
    rogues: list[zenoh.Session] = []
    answered = 0
    try:
        time.sleep(0.5)
        rogues = [_rogue(endpoint, "observer", credentials.passwords["observer"]),
                  _rogue(endpoint, "emulator", credentials.passwords["emulator"]),
                  _rogue(endpoint)]
        observer = rogues[0]
        assert _linked(observer, 60), "the emulator never listened"
        seen: list[tuple[int, float]] = []
        observer.declare_subscriber(keys.meas, lambda s: seen.append(
            HEADER.unpack_from(s.payload.to_bytes())[3:5]))
        procs.append(subprocess.Popen(controller_cmd, stdout=subprocess.DEVNULL))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and procs[0].poll() is None:
            if seen:
                seq, plant_time = seen[-1]
                for rogue in rogues:
                    rogue.put(keys.ctrl, encode_ctrl(10**12 + answered, plant_time, 0, seq,
                                                     0.5, 0.9, 1))
                    rogue.put(keys.meas, encode_meas(answered, plant_time, 0, [1.0], 2))
                answered += 1
            time.sleep(0.005)
        refused_links = [list(r.info.peers_zid()) for r in rogues[1:]]
    finally:
        for rogue in rogues:
            rogue.close()
        for proc in procs:
            proc.wait(timeout=120)
    assert answered > 50, "the rogue never saw the run"
    assert refused_links == [[], []]
    assert all(p.returncode == 0 for p in procs)
    emulator = json.loads((out / "emulator-stats.json").read_text())
    controller = json.loads((out / "controller-stats.json").read_text())
    assert emulator["steps"] == 6000
    assert all(n == 0 for n in emulator["frames"]["rejected"].values())
    assert controller["frames"]["rejected_total"] == 0
    trajectory = read_trajectory(out)
    batch = simulate(builtin("I-A"), "pi+st", duration=6.0)
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))



def test_a_run_over_tls_with_generated_keys(tmp_path):
    """``upfc-hil keys`` then ``upfc-hil run --credentials --tls-dir``: the secured pair runs
    over tls/127.0.0.1 and the controller actuates."""
    keys = tmp_path / "keys"
    made = subprocess.run([sys.executable, "-m", "tools.cli", "keys", "--out", str(keys)],
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    assert "password" not in made.stdout.replace("passwords for", "")
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "tools.cli", "run", "--scenario", "I-A",
                           "--duration", "2", "--mode", "lockstep", "--out", str(out),
                           "--credentials", str(keys / "credentials"), "--tls-dir",
                           str(keys / "pki")], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    emulator = json.loads((out / "emulator-stats.json").read_text())
    assert emulator["controls_applied"] == 100
    secret = (keys / "credentials").read_text().split("\n")[0].partition(":")[2]
    assert secret and secret not in done.stdout + done.stderr


# ---------------------------------------------------------------------------------------
# per-run credentials (upfc-hil run)


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_run_credentials_are_private_random_and_gone_after_the_run(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    with pytest.raises(RuntimeError), ephemeral_credentials() as path:
        assert path.parent == tmp_path / "upfc-hil"
        assert oct(path.stat().st_mode & 0o777) == "0o600"
        assert oct(path.parent.stat().st_mode & 0o777) == "0o700"
        first = load_credentials(path)
        assert sorted(first.passwords) == ["controller", "emulator"]
        with ephemeral_credentials() as other:
            assert load_credentials(other).passwords != first.passwords
        assert not other.exists()
        raise RuntimeError("the run crashed")
    assert not path.exists()  # removed on the way out, whatever happened


def test_a_crashed_run_s_credentials_are_removed_at_the_next_start(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    folder = private_runtime_dir()
    stale = write_credentials(folder / f"run-{_dead_pid()}-0123456789ab.credentials")
    alive = write_credentials(folder / "run-1-0123456789ab.credentials")  # init: alive
    with ephemeral_credentials():
        assert not stale.exists()
        assert alive.exists()  # another run still going: kept


def test_a_private_folder_someone_could_enter_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    (tmp_path / "upfc-hil").mkdir(mode=0o755)
    (tmp_path / "upfc-hil").chmod(0o755)
    with pytest.raises(SecurityError, match="not a private folder"), ephemeral_credentials():
        pass


def _children(pid: int) -> list[int]:
    """The PIDs whose parent is ``pid`` (from /proc)."""
    found = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat_file.parent.name))
    return found


def _emulator_endpoint(run_pid: int, timeout: float) -> tuple[str, str] | None:
    """(listen endpoint, prefix) of the emulator a ``upfc-hil run`` started, read from its
    command line as any process on the host can."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid in _children(run_pid):
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
            except OSError:
                continue
            if "emulator" in argv and "--listen" in argv:
                return argv[argv.index("--listen") + 1], argv[argv.index("--prefix") + 1]
        time.sleep(0.05)
    return None


def _accepts(endpoint: str) -> bool:
    """The endpoint takes TCP connections (the emulator is listening)."""
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    try:
        socket.create_connection((host, int(port)), timeout=0.5).close()
    except OSError:
        return False
    return True


def _hijack(mode: str, out: Path, extra: list[str], duration: float = 6.0) -> dict:
    """A default ``upfc-hil run`` with a rogue on the host that finds the emulator's endpoint
    and prefix and answers every measurement it sees with a well-formed control (without
    credentials, and as the controller with a guessed password). Refused a link, it sees
    nothing to answer."""
    run = subprocess.Popen([sys.executable, "-m", "tools.cli", "run", "--scenario", "I-A",
                            "--duration", str(duration), "--mode", mode, "--out", str(out),
                            *extra], stdout=subprocess.DEVNULL)
    rogues: list[zenoh.Session] = []
    answered = 0
    try:
        found = _emulator_endpoint(run.pid, 60)
        assert found is not None, "the run never started its emulator"
        endpoint, prefix = found
        keys = Keys(prefix)
        assert _wait(lambda: _accepts(endpoint), 60), "the emulator never listened"
        rogues = [_rogue(endpoint), _rogue(endpoint, "controller", "guessed-password")]
        seen: list[tuple[int, float]] = []
        for rogue in rogues:
            rogue.declare_subscriber(keys.meas, lambda s: seen.append(
                HEADER.unpack_from(s.payload.to_bytes())[3:5]))
        links = [0, 0]  # the most peers each rogue had while the run went
        deadline = time.monotonic() + duration + 90
        while True:  # counted once at least: a short run may end before the loop's first turn
            links = [max(n, len(list(r.info.peers_zid()))) for n, r in zip(links, rogues,
                                                                          strict=True)]
            if time.monotonic() >= deadline or run.poll() is not None:
                break
            if seen:
                seq, plant_time = seen[-1]
                for rogue in rogues:
                    rogue.put(keys.ctrl, encode_ctrl(10**12 + answered, plant_time, 0, seq,
                                                     0.5, 0.9, 1))
                answered += 1
            time.sleep(0.005)
    finally:
        for rogue in rogues:
            rogue.close()
        run.wait(timeout=120)
    emulator = json.loads((out / "emulator-stats.json").read_text())
    controller = json.loads((out / "controller-stats.json").read_text())
    return {"exit": run.returncode, "links": links, "answered": answered,
            "emulator": emulator, "controller": controller}


@pytest.mark.slow
def test_a_default_lockstep_run_cannot_be_hijacked_from_the_host(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    seen = _hijack("lockstep", tmp_path / "run", [])
    assert seen["exit"] == 0 and seen["links"] == [0, 0]
    emulator, controller = seen["emulator"], seen["controller"]
    assert emulator["frames"]["rejected_total"] == 0  # nothing foreign even arrived
    assert emulator["controls_applied"] == controller["controls_published"] == 300
    trajectory = read_trajectory(tmp_path / "run")
    batch = simulate(builtin("I-A"), "pi+st", duration=6.0)
    np.testing.assert_array_equal(100.0 * trajectory.column("p78"), batch.column("p78_mw"))
    assert not list((tmp_path / "upfc-hil").iterdir())  # the run's credentials are gone


@pytest.mark.slow
def test_a_default_realtime_run_cannot_be_hijacked_and_insecure_still_runs(tmp_path,
                                                                           monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    seen = _hijack("realtime", tmp_path / "run", [], duration=4.0)
    assert seen["exit"] == 0 and seen["links"] == [0, 0]
    frames = seen["emulator"]["frames"]
    assert frames["rejected_total"] == 0
    # every control that reached the plant was the controller's (none foreign arrived)
    assert frames["accepted"] <= seen["controller"]["controls_published"]
    # lockstep runs as fast as the pair answers: 15 s of plant time leave the rogue time to
    # link (once here a 6 s run ended with the rogue never linked)
    insecure = _hijack("lockstep", tmp_path / "insecure", ["--insecure"], duration=15.0)
    # without authentication anyone could link, see the measurements and answer them (the
    # rogue that offers a password refuses an acceptor without authentication itself)
    assert insecure["exit"] == 0 and insecure["links"] == [1, 0] and insecure["answered"] > 0


def test_tls_settings_keep_the_links_send_buffer(credentials, pki):
    """TLS goes in key by key: one object would reset the link's send buffer, and a TCP
    blackout would block put() again (bridge.session.SEND_BUFFER_BYTES)."""
    from bridge.session import SEND_BUFFER_BYTES

    security = Security("controller", PREFIX, credentials, pki["good"]["controller"])
    config = SessionOptions(connect=("tls/127.0.0.1:7447",)).config()
    for key, value in security.zenoh_keys(None).items():
        config.insert_json5(key, json.dumps(value))
    assert json.loads(config.get_json("transport/link/tls/so_sndbuf")) == SEND_BUFFER_BYTES
    assert json.loads(config.get_json("transport/link/tls/enable_mtls")) is True
