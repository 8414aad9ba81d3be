"""A throwaway PostgreSQL server from Debian's packages (`npm test` installs them), on a free loopback port,
in a temporary folder. As root the cluster belongs to, and runs as, the `postgres` user (PostgreSQL refuses
to run as root). Used by the API tests (conftest.py) and by benchmarks/ratings_load.py."""

import itertools
import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

from sqlalchemy import create_engine, text


class PostgresUnavailable(RuntimeError):
    pass


class TemporaryPostgres:
    def __init__(self) -> None:
        pg_ctls = sorted(Path("/usr/lib/postgresql").glob("*/bin/pg_ctl"))
        if not pg_ctls:
            raise PostgresUnavailable("PostgreSQL is not installed (/usr/lib/postgresql/*/bin/pg_ctl is missing); "
                                      "`npm test` installs it, or as root: apt-get install -y postgresql")
        self.bindir = pg_ctls[-1].parent
        self.root = Path(tempfile.mkdtemp(prefix="exprgen-postgres-"))
        self.as_user: list[str] = []
        if os.geteuid() == 0:
            shutil.chown(self.root, "postgres", "postgres")
            self.as_user = ["runuser", "-u", "postgres", "--"]
        self.data = self.root / "data"
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            self.port = sock.getsockname()[1]
        self._names = itertools.count()
        self._admin = None

    def _run(self, *command: str) -> None:
        result = subprocess.run([*self.as_user, *command], capture_output=True, text=True)
        if result.returncode != 0:
            raise PostgresUnavailable(f"{' '.join(command)} failed:\n{result.stdout}\n{result.stderr}")

    def start(self) -> "TemporaryPostgres":
        self._run(str(self.bindir / "initdb"), "-D", str(self.data), "-U", "exprgen", "--auth=trust", "-E", "UTF8",
                  "--no-sync")
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=300"
        self._run(str(self.bindir / "pg_ctl"), "-D", str(self.data), "-o", options, "-l", str(self.root / "log"),
                  "-w", "start")
        self._admin = create_engine(self.url("postgres"), isolation_level="AUTOCOMMIT")
        return self

    def url(self, database: str) -> str:
        return f"postgresql+psycopg://exprgen@127.0.0.1:{self.port}/{database}"

    def new_database(self) -> str:
        """Creates an empty database; returns its SQLAlchemy URL."""
        name = f"db_{next(self._names)}"
        with self._admin.connect() as connection:
            connection.execute(text(f"CREATE DATABASE {name}"))
        return self.url(name)

    def stop(self) -> None:
        if self._admin is not None:
            self._admin.dispose()
        subprocess.run([*self.as_user, str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", "immediate", "stop"],
                       capture_output=True)
        shutil.rmtree(self.root, ignore_errors=True)
