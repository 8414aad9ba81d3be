"""The database: the engine, its migrations, sessions.

SQLite (the default) gets WAL journaling and enforced foreign keys. Reads run in plain (deferred)
transactions, which never wait in WAL mode. Code that writes calls `begin_write(session)` first: on SQLite
that starts a `BEGIN IMMEDIATE` transaction, which holds the write lock from its start, so a transaction that
reads and then writes (as assigning a task does) waits for the others instead of failing on a stale read
snapshot. The writers queue from BEGIN to COMMIT/ROLLBACK on a Python lock (the threads of one process) and
then on an flock of `<database>-writer.lock` (the server processes on one file): SQLite's own busy handler
waits by sleeping and polling, which under many concurrent writers leaves the database idle most of the
time, while a queued lock wakes the next writer the moment the last one ends. The kernel drops a killed
process's flock, so a crash never leaves the database locked.
PostgreSQL runs its default READ COMMITTED; the code that must not race locks rows (`FOR UPDATE`).
"""

import fcntl
import os
import sqlite3
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Literal

from alembic import command
from alembic.config import Config
from sqlalchemy import Connection, Engine, create_engine, event, make_url, text
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS_DIR = Path(__file__).parent / "migrations"
SQLITE_BUSY_TIMEOUT_MS = 5000
WRITE = "exprgen_write"  # the execution option that makes a SQLite transaction BEGIN IMMEDIATE


def create_db_engine(database_url: str, sqlite_synchronous: Literal["normal", "full"] = "full") -> Engine:
    """An engine for `database_url`; for a SQLite file, its folder is created first.

    `sqlite_synchronous` (SQLite only): "normal" syncs the WAL to disk at checkpoints, not at every commit. A
    committed answer survives the server being killed (it is in the WAL file); after a power cut or an OS crash
    the last commits before it may be missing, the database stays consistent. "full" syncs every commit, so
    even those survive, and costs about a millisecond per commit inside the write lock, which every answer
    queues for (benchmarks/ratings_load.py). PostgreSQL always syncs commits (its own settings decide).
    """
    if sqlite_synchronous not in ("normal", "full"):
        raise ValueError(f"sqlite_synchronous is 'normal' or 'full', not {sqlite_synchronous!r}")
    url = make_url(database_url)
    is_sqlite = url.get_backend_name() == "sqlite"
    sqlite_file = None
    if is_sqlite and url.database and url.database != ":memory:" and not url.database.startswith("file:"):
        sqlite_file = Path(url.database).expanduser()
        sqlite_file.parent.mkdir(parents=True, exist_ok=True)
    if url.get_backend_name() == "postgresql" and url.get_driver_name() in ("psycopg2", "postgresql"):
        url = url.set(drivername="postgresql+psycopg")  # the driver this project installs
    engine = create_engine(url, pool_pre_ping=not is_sqlite)
    if is_sqlite:
        lock_file = sqlite_file.with_name(sqlite_file.name + "-writer.lock") if sqlite_file else None
        writers = _SqliteWriters(timeout_s=SQLITE_BUSY_TIMEOUT_MS / 1000, lock_file=lock_file)
        event.listen(engine, "connect", partial(_configure_sqlite, synchronous=sqlite_synchronous.upper()))
        event.listen(engine, "begin", writers.begin)
        engine.dialect.do_commit = writers.ending(engine.dialect.do_commit)
        engine.dialect.do_rollback = writers.ending(engine.dialect.do_rollback)
        event.listen(engine.pool, "checkin", writers.let_go)
        event.listen(engine.pool, "invalidate", writers.let_go)
    return engine


def _configure_sqlite(dbapi_connection, _connection_record, synchronous: str) -> None:
    # The driver's own transaction handling off: SQLAlchemy's "begin" event issues BEGIN (IMMEDIATE) instead.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    try:
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        _switch_to_wal(cursor)
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.execute("PRAGMA foreign_keys=ON")
    finally:
        cursor.close()


def _switch_to_wal(cursor) -> None:
    # Turning a new database's rollback journal into a WAL needs its exclusive lock. When two processes open
    # it at once, each holding the shared lock the other waits on, SQLite answers one "database is locked" at
    # once rather than wait (its busy handler would deadlock), so the statement is retried: each try lets go
    # of its shared lock. Once the file is in WAL mode the pragma takes no lock.
    deadline = time.monotonic() + SQLITE_BUSY_TIMEOUT_MS / 1000
    while True:
        try:
            cursor.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as error:
            if "locked" not in str(error) or time.monotonic() > deadline:
                raise
            time.sleep(0.005)


class _SqliteWriters:
    """Queues writing transactions, taken at BEGIN IMMEDIATE, given back once their COMMIT or ROLLBACK is done:
    a thread lock for this process's threads, then an flock on `lock_file` (if any) for the other processes on
    the same database. One connection of the process holds them at a time (`_holder`, its DBAPI connection)."""

    def __init__(self, timeout_s: float, lock_file: Path | None) -> None:
        self._lock = threading.Lock()
        self.timeout_s = timeout_s
        self._lock_file = lock_file
        self._fd: int | None = None
        self._pid: int | None = None
        self._holder = None

    def _file_lock(self) -> int | None:
        """This process's descriptor of the lock file (a forked child opens its own: flocks follow the open)."""
        if self._lock_file is None:
            return None
        if self._pid != os.getpid():
            self._fd = os.open(self._lock_file, os.O_RDWR | os.O_CREAT, 0o600)
            self._pid = os.getpid()
        return self._fd

    def begin(self, connection) -> None:
        if not connection.get_execution_options().get(WRITE):
            connection.exec_driver_sql("BEGIN")
            return
        if not self._lock.acquire(timeout=self.timeout_s):
            raise OperationalError("BEGIN IMMEDIATE", None, TimeoutError("database is busy: no write slot in time"))
        self._holder = connection.connection.dbapi_connection
        try:
            if (fd := self._file_lock()) is not None:
                # Blocking: every holder is a short transaction of this server, and a dead one's lock is freed.
                fcntl.flock(fd, fcntl.LOCK_EX)
            connection.exec_driver_sql("BEGIN IMMEDIATE")
        except BaseException:
            self._release_if_held(self._holder)
            raise

    def ending(self, end_transaction: Callable) -> Callable:
        """`end_transaction` (the dialect's do_commit or do_rollback), then the write slot given back. Not at
        SQLAlchemy's commit and rollback events: they come before the driver's COMMIT, and a slot given back
        there let the next writer's BEGIN IMMEDIATE meet SQLite's own lock, held through the COMMIT's sync to
        disk, where SQLite's busy handler sleeps 1, 2, 5, ... up to 100 ms at a time."""

        def end_then_release(connection) -> None:  # the pool's proxy of a DBAPI connection
            try:
                end_transaction(connection)
            finally:
                self._release_if_held(connection.dbapi_connection)

        return end_then_release

    def let_go(self, dbapi_connection, *_args) -> None:
        """A connection back in the pool, or invalidated (then SQLAlchemy calls no do_rollback), holds nothing."""
        self._release_if_held(dbapi_connection)

    def _release_if_held(self, dbapi_connection) -> None:
        if dbapi_connection is None or dbapi_connection is not self._holder:
            return
        self._holder = None
        if self._fd is not None and self._pid == os.getpid():
            fcntl.flock(self._fd, fcntl.LOCK_UN)
        self._lock.release()


def _standalone_options(bind: Engine | Connection) -> dict:
    # On SQLite none: SQLAlchemy's AUTOCOMMIT there would hand transactions back to the driver, which this
    # engine has taken them from (_configure_sqlite); its reads run in a deferred transaction, which never waits.
    return {"isolation_level": "AUTOCOMMIT"} if bind.dialect.name == "postgresql" else {}


def read_alone(session: Session) -> None:
    """Run the session's next statement outside any transaction, where the database allows it (PostgreSQL:
    autocommit), for a request that reads with one statement, which sees one snapshot either way. A transaction
    that only read ends in a ROLLBACK, and at every ROLLBACK psycopg forgets the statements it has prepared on
    the connection and deallocates them on the server: the read would be planned again each time, and so would
    every statement of the requests that next use the connection (benchmarks/ratings_load.py: half of
    PostgreSQL's CPU a request under the raters' load). Call it before the session's first statement."""
    session.connection(execution_options=_standalone_options(session.get_bind()))


def begin_write(session: Session) -> None:
    """End the session's transaction, if any (its objects stay loaded), and start one that will write."""
    session.commit()
    session.connection(execution_options={WRITE: True})


def create_session_factory(engine: Engine) -> sessionmaker:
    return sessionmaker(engine, expire_on_commit=False)


def migrate(engine: Engine) -> None:
    """Bring the database's tables up to the newest migration (a no-op when they are)."""
    # A writing transaction from the start: on SQLite, processes starting at once queue on BEGIN IMMEDIATE.
    with engine.connect().execution_options(**{WRITE: True}) as connection:
        sqlite = connection.dialect.name == "sqlite"
        if sqlite:
            # Alembic's batch mode rebuilds a SQLite table by copy, drop and rename; with foreign keys on, the
            # drop would cascade and delete every row that refers to it. The pragma only acts outside a
            # transaction, so it goes to the driver's connection before BEGIN; the keys are checked before
            # COMMIT instead.
            connection.connection.driver_connection.execute("PRAGMA foreign_keys=OFF")
        try:
            with connection.begin():
                upgrade(connection)
                if sqlite and (broken := connection.exec_driver_sql("PRAGMA foreign_key_check").all()):
                    raise RuntimeError(f"migration left rows whose foreign keys point nowhere: {broken[:5]}")
        finally:
            if sqlite:
                connection.connection.driver_connection.execute("PRAGMA foreign_keys=ON")


def upgrade(connection: Connection, revision: str = "head") -> None:
    """Run the migrations up to `revision` in `connection`'s open transaction: they take effect at its COMMIT,
    and another process migrating the same database waits for that COMMIT (see migrations/env.py)."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.attributes["connection"] = connection
    command.upgrade(config, revision)


class Schema:
    """Runs the migrations once per process: at start, or at the first request if the database was not
    reachable then (the server still starts, and /api/health says what is wrong)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.ready = False
        self._lock = threading.Lock()

    def ensure(self) -> None:
        """Migrate if not done yet; raises the database's error when it cannot."""
        if self.ready:
            return
        with self._lock:
            if not self.ready:
                migrate(self.engine)
                self.ready = True


def ping(engine: Engine) -> None:
    """Raise if the database cannot answer `SELECT 1` (outside a transaction, as `read_alone`)."""
    with engine.connect().execution_options(**_standalone_options(engine)) as connection:
        connection.execute(text("SELECT 1")).scalar_one()
