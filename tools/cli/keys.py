"""``upfc-hil keys``: a run's credentials and TLS certificates for authenticated actuation, and
the certificates of a Dask cluster over TLS (``upfc-hil study --scheduler tls://``)."""

import argparse
from pathlib import Path

from tools.cli.arguments import writable_dir

HELP = ("make a run's credentials (random passwords) and TLS certificates for authenticated "
        "actuation, and a Dask cluster's TLS certificates")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="folder (made private)")
    parser.add_argument("--host", action="append", default=None,
                        help="host name or address the certificates are for (repeatable; "
                             "default 127.0.0.1 and localhost; Dask checks its CA, not the "
                             "host name)")


def run(args: argparse.Namespace) -> int:
    from bridge.security import make_certificates, write_credentials
    from tools.studies.engine import make_dask_certificates

    out = writable_dir(args.out)
    credentials = write_credentials(out / "credentials")
    hosts = tuple(args.host or ("127.0.0.1", "localhost"))
    pki = make_certificates(out / "pki", hosts)
    dask = make_dask_certificates(out / "dask", hosts)
    tls = (f"--tls-ca-file {dask.ca} --tls-cert {dask.certificate} "
           f"--tls-key {dask.private_key}")
    print(f"wrote {credentials} (passwords for {', '.join(pki)}; mode 0600) and the "
          f"certificates in {out / 'pki'} for {', '.join(hosts)}")
    print(f"use: upfc-hil run ... --credentials {credentials} [--tls-dir {out / 'pki'}]")
    print(f"wrote a Dask cluster's CA and certificate in {out / 'dask'} (copy the folder to "
          f"every worker host); use:\n"
          f"  dask scheduler --protocol tls --port 8786 {tls}\n"
          f"  dask worker tls://SCHEDULER:8786 --nthreads 1 {tls}\n"
          f"  upfc-hil study ... --scheduler tls://SCHEDULER:8786 --scheduler-tls {out / 'dask'}")
    return 0
