"""
A PostgreSQL server for the distributed-tuning tests: the one answering on 127.0.0.1:5432 when
there is one (these machines and CI start it), else a throwaway server started from the installed
binaries, so that the README's test command passes on a fresh machine too.
"""

import glob
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

DEFAULT_URL = "postgresql://postgres@127.0.0.1:5432/test"


def answers(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket() as connection:
        connection.settimeout(1.0)
        return connection.connect_ex((host, port)) == 0


def find_binaries() -> Path | None:
    """The folder of ``initdb`` and ``pg_ctl``: on the PATH, or Debian's /usr/lib/postgresql/<version>/bin."""
    on_path = shutil.which("initdb")
    if on_path and shutil.which("pg_ctl"):
        # (a link on the PATH leads to the folder with the other binaries, createdb among them)
        return Path(on_path).resolve().parent
    debian = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return Path(debian[-1]).parent if debian else None


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@contextmanager
def throwaway_server(binaries: Path) -> Iterator[str]:
    """Start a server in a temporary folder on a free port (trust auth), yield its URL, then stop it."""
    # PostgreSQL refuses to run as root: run it as the postgres user then
    as_user = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
    folder = Path(tempfile.mkdtemp(prefix="sb3-dfp-postgres-"))
    if as_user:
        shutil.chown(folder, "postgres")
    data, port = folder / "data", _free_port()
    try:
        subprocess.run(
            [*as_user, binaries / "initdb", "-D", data, "-U", "postgres", "--auth=trust"], check=True, capture_output=True
        )
        options = f"-p {port} -k {folder} -c listen_addresses=127.0.0.1"
        start = [*as_user, binaries / "pg_ctl", "-D", data, "-o", options, "-l", folder / "log", "-w", "start"]
        subprocess.run(start, check=True, capture_output=True)
        try:
            subprocess.run(
                [*as_user, binaries / "createdb", "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "test"], check=True
            )
            yield f"postgresql://postgres@127.0.0.1:{port}/test"
        finally:
            subprocess.run([*as_user, binaries / "pg_ctl", "-D", data, "-m", "immediate", "stop"], capture_output=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
