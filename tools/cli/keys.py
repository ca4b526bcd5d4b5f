"""``upfc-hil keys``: a run's credentials and TLS certificates for authenticated actuation."""

import argparse
from pathlib import Path

from tools.cli.arguments import writable_dir

HELP = ("make a run's credentials (random passwords) and TLS certificates for authenticated "
        "actuation")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="folder (made private)")
    parser.add_argument("--host", action="append", default=None,
                        help="host name or address the certificates are for (repeatable; "
                             "default 127.0.0.1 and localhost)")


def run(args: argparse.Namespace) -> int:
    from bridge.security import make_certificates, write_credentials

    out = writable_dir(args.out)
    credentials = write_credentials(out / "credentials")
    hosts = tuple(args.host or ("127.0.0.1", "localhost"))
    pki = make_certificates(out / "pki", hosts)
    print(f"wrote {credentials} (passwords for {', '.join(pki)}; mode 0600) and the "
          f"certificates in {out / 'pki'} for {', '.join(hosts)}")
    print(f"use: upfc-hil run ... --credentials {credentials} [--tls-dir {out / 'pki'}]")
    return 0
