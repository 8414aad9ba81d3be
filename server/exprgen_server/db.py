"""The database: the engine, its migrations, sessions.

SQLite (the default) gets WAL journaling and enforced foreign keys. Reads run in plain (deferred)
transactions, which never wait in WAL mode. Code that writes calls `begin_write(session)` first: on SQLite
that starts a `BEGIN IMMEDIATE` transaction, which holds the write lock from its start, so a transaction that
reads and then writes (as assigning a task does) waits for the others instead of failing on a stale read
snapshot. Within one process the writers queue on a Python lock from BEGIN to COMMIT/ROLLBACK: SQLite's own
busy handler waits by sleeping and polling, which under many concurrent writers leaves the database idle
most of the time. (Other processes on the same file still meet busy_timeout.)
PostgreSQL runs its default READ COMMITTED; the code that must not race locks rows (`FOR UPDATE`).
"""

import threading
from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event, make_url, text
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS_DIR = Path(__file__).parent / "migrations"
SQLITE_BUSY_TIMEOUT_MS = 5000
WRITE = "exprgen_write"  # the execution option that makes a SQLite transaction BEGIN IMMEDIATE


def create_db_engine(database_url: str) -> Engine:
    """An engine for `database_url`; for a SQLite file, its folder is created first."""
    url = make_url(database_url)
    is_sqlite = url.get_backend_name() == "sqlite"
    if is_sqlite and url.database and url.database != ":memory:" and not url.database.startswith("file:"):
        Path(url.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
    if url.get_backend_name() == "postgresql" and url.get_driver_name() in ("psycopg2", "postgresql"):
        url = url.set(drivername="postgresql+psycopg")  # the driver this project installs
    engine = create_engine(url, pool_pre_ping=not is_sqlite)
    if is_sqlite:
        writers = _SqliteWriters(timeout_s=SQLITE_BUSY_TIMEOUT_MS / 1000)
        event.listen(engine, "connect", _configure_sqlite)
        event.listen(engine, "begin", writers.begin)
        event.listen(engine, "commit", writers.end)
        event.listen(engine, "rollback", writers.end)
        event.listen(engine.pool, "checkin", writers.checkin)
    return engine


def _configure_sqlite(dbapi_connection, _connection_record) -> None:
    # The driver's own transaction handling off: SQLAlchemy's "begin" event issues BEGIN (IMMEDIATE) instead.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    try:
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
    finally:
        cursor.close()


class _SqliteWriters:
    """Queues one process's writing transactions on a lock, taken at BEGIN IMMEDIATE, given back at the end."""

    HELD = "exprgen_holds_write_lock"

    def __init__(self, timeout_s: float) -> None:
        self._lock = threading.Lock()
        self.timeout_s = timeout_s

    def begin(self, connection) -> None:
        if not connection.get_execution_options().get(WRITE):
            connection.exec_driver_sql("BEGIN")
            return
        if not self._lock.acquire(timeout=self.timeout_s):
            raise OperationalError("BEGIN IMMEDIATE", None, TimeoutError("database is busy: no write slot in time"))
        connection.info[self.HELD] = True
        try:
            connection.exec_driver_sql("BEGIN IMMEDIATE")
        except BaseException:
            self.end(connection)
            raise

    def end(self, connection, *_args) -> None:
        if connection.info.pop(self.HELD, False):
            self._lock.release()

    def checkin(self, _dbapi_connection, connection_record) -> None:
        """A connection back in the pool holds nothing (if its transaction was never ended, say)."""
        if connection_record.info.pop(self.HELD, False):
            self._lock.release()


def begin_write(session: Session) -> None:
    """End the session's transaction, if any (its objects stay loaded), and start one that will write."""
    session.commit()
    session.connection(execution_options={WRITE: True})


def create_session_factory(engine: Engine) -> sessionmaker:
    return sessionmaker(engine, expire_on_commit=False)


def migrate(engine: Engine) -> None:
    """Bring the database's tables up to the newest migration (a no-op when they are)."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    # A writing transaction from the start: on SQLite, processes starting at once queue on BEGIN IMMEDIATE.
    with engine.connect().execution_options(**{WRITE: True}) as connection, connection.begin():
        config.attributes["connection"] = connection
        command.upgrade(config, "head")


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
    """Raise if the database cannot answer `SELECT 1`."""
    with engine.connect() as connection:
        connection.execute(text("SELECT 1")).scalar_one()
