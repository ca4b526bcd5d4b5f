"""Authenticated actuation: Zenoh user/password authentication, access control and TLS.

Who may do what (one run, key prefix ``P``; identities are the roles ``emulator``,
``controller`` and a read-only ``observer``):

- ``P/ctrl`` is put by the controller only; ``P/meas`` and ``P/event`` by the emulator only;
  a liveliness token ``P/alive/R`` is declared by role ``R`` only; the observer only
  subscribes.
- Every session runs Zenoh's access control with ``default_permission: deny`` and allow
  rules for exactly the traffic above, so a control from anybody else never reaches the
  emulator's decoder (it is not even counted as rejected: it does not arrive).

What Zenoh 1.10 does, measured on loopback (see tests/test_security.py):

- user/password authentication is one-way: the side that *opens* a link proves its password
  (HMAC of the acceptor's nonce) to the side that *accepts* it, which looks it up in its
  ``dictionary_file``. An acceptor with authentication on refuses an opener without
  credentials or with a wrong password (the link never comes up); an opener with credentials
  refuses an acceptor without authentication, but cannot check the acceptor's identity.
- access control is enforced by each node on its own links: ``ingress`` for what arrives,
  ``egress`` for what it sends. A ``usernames`` subject matches only on the accepting side
  (the opener never learns the acceptor's user name, so such a rule never matches there);
  ``cert_common_names`` match on both sides of a mutual-TLS link.

Hence the topology: the emulator listens and verifies everybody (its dictionary holds the
controller's and the observer's passwords, not its own: nobody may connect as the emulator);
the controller and the observer connect to it. With TLS (mutual, one certificate per role,
common name ``upfc-hil-<role>``) the connecting side also checks who it reached: the server
name against the certificate and the common name in its access control; without TLS it
trusts the endpoint it was given. The passwords go over plain TCP as an HMAC an eavesdropper
can attack offline: across hosts use TLS.

Credentials: a file (``role:password`` lines or a JSON object ``{"role": "password"}``,
refused unless only its owner can read it) or the environment (``UPFC_HIL_CREDENTIALS``
naming such a file, else ``UPFC_HIL_<ROLE>_PASSWORD``). Passwords never appear in a repr,
a message or a log; the dictionary Zenoh reads is a private temporary file that exists only
while the session opens. Never print the ``zenoh.Config`` of a secure session: its ``str``
contains the password.
"""

import argparse
import ipaddress
import json
import os
import re
import secrets
import shutil
import stat
import subprocess
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

ROLES = ("emulator", "controller", "observer")
ENV_CREDENTIALS = "UPFC_HIL_CREDENTIALS"
CN_PREFIX = "upfc-hil-"
MIN_PASSWORD_LENGTH = 8
"""Short passwords fall to an offline search of one recorded handshake."""

ACCEPTS: dict[str, tuple[str, ...]] = {"emulator": ("controller", "observer"),
                                       "controller": (), "observer": ()}
"""Whose connections each role accepts (its dictionary): only the emulator listens."""

_PUBLISHES = {"emulator": ("meas", "event"), "controller": ("ctrl",), "observer": ()}
_SUBSCRIBES = {"emulator": ("ctrl",), "controller": ("meas", "event"),
               "observer": ("meas", "event")}
_WATCH = ("declare_liveliness_subscriber", "liveliness_query")


def env_password(role: str) -> str:
    """The environment variable holding ``role``'s password."""
    return f"UPFC_HIL_{role.upper()}_PASSWORD"


class SecurityError(ValueError):
    """A credential or certificate problem; the message never contains a secret."""


def _check_role(role: str) -> str:
    if role not in ROLES:
        raise SecurityError(f"unknown identity {role!r}: expected one of {', '.join(ROLES)}")
    return role


def _check_private(path: Path, what: str) -> None:
    """Refuse a secret file that is not a regular file or that others may read (as ssh does)."""
    try:
        st = path.stat()
    except OSError as exc:
        raise SecurityError(f"{what} {path}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SecurityError(f"{what} {path} is not a regular file")
    if st.st_mode & 0o077:
        raise SecurityError(f"{what} {path} is accessible by group or others (mode "
                            f"{stat.S_IMODE(st.st_mode):04o}); run: chmod 600 {path}")


def _check_password(role: str, password: object, where: str) -> str:
    if not isinstance(password, str) or not password:
        raise SecurityError(f"the password for {role!r} ({where}) is empty or not a string")
    if len(password) < MIN_PASSWORD_LENGTH:
        raise SecurityError(f"the password for {role!r} ({where}) is shorter than "
                            f"{MIN_PASSWORD_LENGTH} characters")
    if password != password.strip() or not password.isprintable():
        # Zenoh's dictionary trims blanks, and a newline would end its line
        raise SecurityError(f"the password for {role!r} ({where}) has leading or trailing "
                            f"blanks or unprintable characters")
    return password


@dataclass(frozen=True)
class Credentials:
    """Passwords by role, and where they came from (for messages). The repr shows no secret."""

    passwords: Mapping[str, str] = field(repr=False)
    source: str = "given"

    def __repr__(self) -> str:
        return f"Credentials(roles={sorted(self.passwords)}, source={self.source!r})"

    def password(self, role: str) -> str:
        _check_role(role)
        if role not in self.passwords:
            hint = (f"set {env_password(role)}" if self.source == "environment"
                    else f"add a {role!r} entry")
            raise SecurityError(f"no password for {role!r} in {self.source}: {hint}")
        return self.passwords[role]


def _parse_credentials(text: str, where: str) -> dict[str, str]:
    if text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SecurityError(f"{where}: not valid JSON (line {exc.lineno})") from None
        if not isinstance(data, dict):
            raise SecurityError(f"{where}: expected a JSON object of role: password")
        pairs = list(data.items())
    else:
        pairs = []
        for number, line in enumerate(text.splitlines(), 1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            if ":" not in line:  # the line itself may be a password: do not quote it
                raise SecurityError(f"{where}, line {number}: expected role:password")
            role, password = line.split(":", 1)
            pairs.append((role.strip(), password))
    passwords: dict[str, str] = {}
    for role, password in pairs:
        if role not in ROLES:  # not quoted: a misplaced password may be what is there
            raise SecurityError(f"{where}: an entry names an unknown identity, expected "
                                f"one of {', '.join(ROLES)}")
        if role in passwords:
            raise SecurityError(f"{where}: {role!r} appears twice")
        passwords[role] = _check_password(role, password, where)
    return passwords


def load_credentials(path: Path | str | None = None,
                     environ: Mapping[str, str] | None = None) -> Credentials:
    """Credentials from ``path``, else from the file named by ``UPFC_HIL_CREDENTIALS``, else
    from the ``UPFC_HIL_<ROLE>_PASSWORD`` variables; a SecurityError when there are none."""
    environ = os.environ if environ is None else environ
    if path is None and environ.get(ENV_CREDENTIALS):
        path = environ[ENV_CREDENTIALS]
    if path is not None:
        path = Path(path)
        where = f"credentials file {path}"
        _check_private(path, "credentials file")
        passwords = _parse_credentials(path.read_text(encoding="utf-8"), where)
        if not passwords:
            raise SecurityError(f"{where} holds no password")
        return Credentials(passwords, where)
    passwords = {role: _check_password(role, environ[env_password(role)], env_password(role))
                 for role in ROLES if environ.get(env_password(role))}
    if not passwords:
        names = ", ".join(env_password(role) for role in ROLES)
        raise SecurityError(f"no credentials: give a credentials file (--credentials or "
                            f"{ENV_CREDENTIALS}) or set {names}")
    return Credentials(passwords, "environment")


def write_credentials(path: Path | str, roles: tuple[str, ...] = ROLES) -> Path:
    """A new credentials file with random passwords, created 0600 (never overwritten)."""
    path = Path(path)
    lines = "".join(f"{_check_role(r)}:{secrets.token_urlsafe(24)}\n" for r in roles)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SecurityError(f"{path} exists; remove it first to make new passwords") from None
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(lines)
    return path


RUN_CREDENTIALS_GLOB = "run-*.credentials"


def private_runtime_dir() -> Path:
    """A folder only this user may enter, for per-run secrets: ``$XDG_RUNTIME_DIR/upfc-hil``,
    else ``<tmp>/upfc-hil-<uid>``. Refused when it is a link, someone else's, or open to
    others (another user could have made it first in a shared /tmp)."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    folder = (Path(runtime) / "upfc-hil" if runtime
              else Path(tempfile.gettempdir()) / f"upfc-hil-{os.getuid()}")
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        st = folder.lstat()
    except OSError as exc:
        raise SecurityError(f"cannot make the private folder {folder}: {exc.strerror}") from None
    if (not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid()
            or stat.S_IMODE(st.st_mode) & 0o077):
        raise SecurityError(f"{folder} is not a private folder of this user (a link, another "
                            f"user's, or open to others): remove it or set XDG_RUNTIME_DIR")
    return folder


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # somebody else's process
    return True


def remove_stale_credentials(folder: Path) -> list[Path]:
    """Remove the per-run credentials whose run is gone (a supervisor that crashed or was
    killed cannot remove its own); returns what was removed. The file names carry the
    supervisor's PID."""
    removed = []
    for path in folder.glob(RUN_CREDENTIALS_GLOB):
        try:
            pid = int(path.name.split("-")[1])
        except (IndexError, ValueError):
            continue
        if not _process_alive(pid):
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


@contextmanager
def ephemeral_credentials(roles: tuple[str, ...] = ("emulator", "controller")) -> Iterator[Path]:
    """Random passwords for one run's processes, in a private file (0600, in
    ``private_runtime_dir``) named for this process, removed when the run ends; the stale
    files of runs that crashed are removed first. Anyone else on the host, not knowing the
    passwords, cannot link to the run (a process of the same user could read the file, as
    it could read the processes' memory)."""
    folder = private_runtime_dir()
    remove_stale_credentials(folder)
    path = write_credentials(folder / f"run-{os.getpid()}-{secrets.token_hex(6)}.credentials",
                             roles)
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------
# certificates


@dataclass(frozen=True)
class TlsFiles:
    """One identity's TLS material: the CA to trust, its certificate and its private key."""

    ca: Path
    certificate: Path
    private_key: Path


def common_name(role: str) -> str:
    return CN_PREFIX + _check_role(role)


def _san(hosts: tuple[str, ...]) -> str:
    names = []
    for host in hosts:
        try:
            names.append(f"IP:{ipaddress.ip_address(host)}")
        except ValueError:
            if not re.fullmatch(r"[A-Za-z0-9*]([A-Za-z0-9.-]*[A-Za-z0-9])?", host):
                raise SecurityError(f"not a host name or IP address: {host!r}") from None
            names.append(f"DNS:{host}")
    if not names:
        raise SecurityError("at least one host name or address is needed")
    return ",".join(names)


def _openssl(*args: str) -> None:
    if shutil.which("openssl") is None:
        raise SecurityError("the openssl command is needed to make certificates")
    done = subprocess.run(["openssl", *args], capture_output=True, text=True, timeout=60,
                          check=False)
    if done.returncode != 0:
        raise SecurityError(f"openssl {args[0]} failed: {done.stderr.strip()[-300:]}")


def make_pki(folder: Path | str, hosts: tuple[str, ...], identities: Mapping[str, str],
             days: int = 365, overwrite: bool = False) -> None:
    """A private CA and one certificate per identity (``{file stem: common name}``, the
    ``hosts`` as subject alternative names, server and client use) in ``folder`` (made 0700):
    ``ca.pem``, ``<stem>.pem``, ``<stem>.key`` (0600). The CA key is destroyed once they are
    signed, so nobody can issue another; make a new set to add a host."""
    folder = Path(folder)
    names = ["ca.pem"] + [f"{stem}{ext}" for stem in identities for ext in (".pem", ".key")]
    if not overwrite and any((folder / n).exists() for n in names):
        raise SecurityError(f"{folder} already holds certificates; pass overwrite=True")
    san = _san(tuple(hosts))
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)  # an existing folder is kept as is
    ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes")
    with tempfile.TemporaryDirectory(dir=folder, prefix=".pki-") as scratch:
        tmp = Path(scratch)
        _openssl("req", "-x509", *ec, "-keyout", str(tmp / "ca.key"), "-out",
                 str(tmp / "ca.pem"), "-days", str(days), "-subj", "/CN=upfc-hil CA",
                 "-addext", "basicConstraints=critical,CA:TRUE",
                 "-addext", "keyUsage=critical,keyCertSign,cRLSign")
        (tmp / "leaf.cnf").write_text(
            "basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\n"
            f"extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName={san}\n")
        for stem, cn in identities.items():
            _openssl("req", "-new", *ec, "-keyout", str(tmp / f"{stem}.key"), "-out",
                     str(tmp / f"{stem}.csr"), "-subj", f"/CN={cn}")
            _openssl("x509", "-req", "-in", str(tmp / f"{stem}.csr"), "-CA",
                     str(tmp / "ca.pem"), "-CAkey", str(tmp / "ca.key"), "-set_serial",
                     f"0x{secrets.token_hex(16)}", "-days", str(days), "-extfile",
                     str(tmp / "leaf.cnf"), "-out", str(tmp / f"{stem}.pem"))
            (tmp / f"{stem}.key").chmod(0o600)
        for name in names:
            os.replace(tmp / name, folder / name)


def make_certificates(folder: Path | str, hosts: tuple[str, ...] = ("127.0.0.1", "localhost"),
                      roles: tuple[str, ...] = ROLES, days: int = 365,
                      overwrite: bool = False) -> dict[str, TlsFiles]:
    """The run's certificates (``make_pki``): one per role, CN ``upfc-hil-<role>``. Every
    certificate names every host: any role may be the one that listens."""
    make_pki(folder, hosts, {role: common_name(role) for role in roles}, days, overwrite)
    return {role: tls_files(folder, role) for role in roles}


def pki_files(folder: Path | str, stem: str) -> TlsFiles:
    """The files of identity ``stem`` in a folder made by ``make_pki`` (the key must be
    0600)."""
    folder = Path(folder)
    files = TlsFiles(folder / "ca.pem", folder / f"{stem}.pem", folder / f"{stem}.key")
    for path in (files.ca, files.certificate):
        if not path.is_file():
            raise SecurityError(f"TLS: {path} is missing (upfc-hil keys makes it)")
    _check_private(files.private_key, "TLS private key")
    return files


def tls_files(folder: Path | str, role: str) -> TlsFiles:
    """``role``'s files in a folder made by ``make_certificates``."""
    return pki_files(folder, _check_role(role))


# ---------------------------------------------------------------------------------------
# the zenoh configuration


def _check_prefix(prefix: str) -> str:
    """A run prefix without wildcards: a rule on ``a/*`` would cover every run."""
    try:
        zenoh.KeyExpr(prefix)
    except zenoh.ZError:
        raise SecurityError(f"the key prefix {prefix!r} is not a valid key expression") from None
    if any(c in prefix for c in "*$"):
        raise SecurityError(f"the key prefix {prefix!r} must not contain wildcards")
    return prefix


@dataclass(frozen=True)
class Security:
    """How one process (``role``) secures its session for the run under ``prefix``.

    ``accepts`` (default ``ACCEPTS[role]``) are the identities allowed to connect to this
    session; passwords of optional ones (the observer) may be absent. The repr shows no
    secret."""

    role: str
    prefix: str
    credentials: Credentials
    tls: TlsFiles | None = None
    accepts: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        _check_role(self.role)
        _check_prefix(self.prefix)
        for role in self.accepts or ():
            _check_role(role)
        self.credentials.password(self.role)  # fail at start-up, not at open
        if self.role == "emulator" and self.accepts is None:
            self.credentials.password("controller")

    @property
    def accepted(self) -> tuple[str, ...]:
        """The identities in this session's dictionary (optional ones only if known)."""
        if self.accepts is not None:
            return self.accepts
        return tuple(r for r in ACCEPTS[self.role]
                     if r == "controller" or r in self.credentials.passwords)

    def _subject(self, role: str) -> dict:
        """A remote identity: by user name where this role accepts (it verified the password),
        and by certificate common name under TLS (checked on either side)."""
        subject: dict = {"id": role}
        if self.role == "emulator":
            subject["usernames"] = [role]
        if self.tls is not None:
            subject["cert_common_names"] = [common_name(role)]
        return subject

    def access_control(self) -> dict:
        """The ``access_control`` section: deny by default, allow this run's traffic only."""
        p = self.prefix
        me = self.role
        peers = ("controller", "observer") if me == "emulator" else ("emulator",)
        own = [f"{p}/{k}" for k in _PUBLISHES[me]]
        rules = [{"id": f"{me}-sends", "permission": "allow", "flows": ["egress"],
                  "messages": ["put"], "key_exprs": own}] if own else []
        rules.append({"id": f"{me}-declares", "permission": "allow", "flows": ["egress"],
                      "messages": ["liveliness_token"], "key_exprs": [f"{p}/alive/{me}"]})
        rules.append({"id": f"{me}-subscribes", "permission": "allow", "flows": ["egress"],
                      "messages": ["declare_subscriber"],
                      "key_exprs": [f"{p}/{k}" for k in _SUBSCRIBES[me]]})
        rules.append({"id": "watch", "permission": "allow", "flows": ["ingress", "egress"],
                      "messages": list(_WATCH), "key_exprs": [f"{p}/alive/**"]})
        subjects = [{"id": "authenticated"}]
        policies = [{"id": f"{me}-own", "subjects": ["authenticated"],
                     "rules": [r["id"] for r in rules]}]
        for peer in peers:
            peer_rules = [{"id": f"{peer}-declares", "permission": "allow",
                           "flows": ["ingress"], "messages": ["liveliness_token"],
                           "key_exprs": [f"{p}/alive/{peer}"]}]
            if _PUBLISHES[peer]:
                peer_rules.append({"id": f"{peer}-sends", "permission": "allow",
                                   "flows": ["ingress"], "messages": ["put"],
                                   "key_exprs": [f"{p}/{k}" for k in _PUBLISHES[peer]]})
            peer_rules.append({"id": f"{peer}-subscribes", "permission": "allow",
                               "flows": ["ingress"], "messages": ["declare_subscriber"],
                               "key_exprs": [f"{p}/{k}" for k in _SUBSCRIBES[peer]]})
            rules.extend(peer_rules)
            subjects.append(self._subject(peer))
            policies.append({"id": f"{peer}-in", "subjects": [peer],
                             "rules": [r["id"] for r in peer_rules]})
        return {"enabled": True, "default_permission": "deny", "rules": rules,
                "subjects": subjects, "policies": policies}

    def zenoh_keys(self, dictionary_file: Path | None) -> dict:
        """The zenoh config keys (for ``zenoh.Config.insert_json5``) of this session.

        Contains the password: never print or log it. ``dictionary_file`` must exist until
        the session is open (``dictionary()`` writes it); None when ``accepted`` is empty."""
        usrpwd = {"user": self.role, "password": self.credentials.password(self.role)}
        if dictionary_file is not None:
            usrpwd["dictionary_file"] = str(dictionary_file)
        keys: dict = {"transport/auth/usrpwd": usrpwd,
                      "access_control": self.access_control(),
                      # the topology is the configured endpoints: nothing learned from peers
                      "scouting/gossip/enabled": False,
                      "scouting/multicast/enabled": False}
        if self.tls is not None:
            keys["transport/link/protocols"] = ["tls"]  # no plain-TCP fallback
            # key by key: one object would replace the session's other TLS link settings
            # (its send buffer, bridge.session.SEND_BUFFER_BYTES)
            keys.update({f"transport/link/tls/{name}": value for name, value in {
                "root_ca_certificate": str(self.tls.ca),
                "listen_certificate": str(self.tls.certificate),
                "listen_private_key": str(self.tls.private_key),
                "connect_certificate": str(self.tls.certificate),
                "connect_private_key": str(self.tls.private_key),
                # not close_link_on_expiration: with the low-latency transport zenoh 1.10.2
                # panics when such a link closes ("handle should be set", tls.rs:192)
                "enable_mtls": True, "verify_name_on_connect": True}.items()})
        return keys

    def redacted_keys(self) -> dict:
        """``zenoh_keys`` with the password masked: safe to print, log or document."""
        keys = self.zenoh_keys(Path("<private temporary file>") if self.accepted else None)
        keys["transport/auth/usrpwd"]["password"] = "***"
        return keys

    @contextmanager
    def dictionary(self) -> Iterator[Path | None]:
        """The user:password dictionary of ``accepted`` in a private 0600 file, removed on
        exit (Zenoh reads it once, when the session opens). None when nobody is accepted."""
        if not self.accepted:
            yield None
            return
        fd, name = tempfile.mkstemp(prefix="upfc-hil-users-", suffix=".txt")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                for role in self.accepted:
                    f.write(f"{role}:{self.credentials.password(role)}\n")
            yield Path(name)
        finally:
            Path(name).unlink(missing_ok=True)

    def check_topology(self, mode: str, listen: tuple[str, ...],
                       connect: tuple[str, ...]) -> None:
        """The emulator must accept the controller's link (only the accepting side knows who
        connected); the others must not accept anybody. Peer mode only (a router would be
        the one to enforce)."""
        if mode != "peer":
            raise SecurityError("authenticated actuation needs peer mode")
        if self.role == "emulator" and (connect or not listen):
            raise SecurityError("with authentication the emulator must listen and not "
                                "connect: only the side that accepts a link verifies the "
                                "password of the side that opened it")
        if self.role != "emulator" and (listen or not connect):
            raise SecurityError(f"with authentication the {self.role} must connect to the "
                                f"emulator and not listen")
        if self.tls is not None:
            for endpoint in (*listen, *connect):
                if not endpoint.startswith("tls/"):
                    raise SecurityError(f"endpoint {endpoint!r}: with TLS on, endpoints "
                                        f"are tls/HOST:PORT")

    def open(self, config: zenoh.Config) -> zenoh.Session:
        """Insert the keys into ``config`` and open the session (the dictionary file exists
        only meanwhile). A failure is a SecurityError without the secret."""
        with self.dictionary() as dictionary_file:
            try:
                for key, value in self.zenoh_keys(dictionary_file).items():
                    config.insert_json5(key, json.dumps(value))
                return zenoh.open(config)
            except zenoh.ZError as exc:  # a value error would quote the value: redact
                message = str(exc)
                for role in self.credentials.passwords:
                    message = message.replace(self.credentials.passwords[role], "***")
                raise SecurityError(f"cannot open the secure zenoh session: "
                                    f"{message}") from None


# ---------------------------------------------------------------------------------------
# command line


def add_security_arguments(parser: argparse.ArgumentParser,
                           run_makes_credentials: bool = False) -> None:
    """``--secure``, ``--credentials FILE`` and ``--tls-dir DIR`` (either implies --secure);
    the group's description says what happens without them."""
    description = (
        "by default the run makes its own credentials for its two processes (random, "
        "removed at its end) and nobody else can link to it; --credentials gives yours"
        if run_makes_credentials else
        "without --secure or --credentials this process is unauthenticated: anyone on this "
        "host can then actuate the plant (upfc-hil run authenticates by default)")
    group = parser.add_argument_group("security (authenticated actuation)", description)
    group.add_argument("--secure", action="store_true",
                       help="authenticate with a password and enforce access control "
                            f"(passwords from --credentials, {ENV_CREDENTIALS} or "
                            "UPFC_HIL_<ROLE>_PASSWORD)")
    group.add_argument("--credentials", type=Path, metavar="FILE",
                       help="role:password lines or a JSON object; must be mode 0600")
    group.add_argument("--tls-dir", type=Path, metavar="DIR",
                       help="TLS with the certificates in DIR (ca.pem, <role>.pem, "
                            "<role>.key): endpoints are tls/HOST:PORT")


def security_from_args(args: argparse.Namespace, role: str, prefix: str) -> Security | None:
    """The Security of ``role`` for a command line, or None when none was asked for."""
    if not (args.secure or args.credentials or args.tls_dir):
        return None
    tls = tls_files(args.tls_dir, role) if args.tls_dir else None
    return Security(role, prefix, load_credentials(args.credentials), tls)
