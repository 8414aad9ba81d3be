"""Alembic's environment: run by `exprgen_server.db.migrate()` with the server's own connection, inside the
transaction `migrate()` commits.

On PostgreSQL a transaction-level advisory lock makes concurrent starts (several workers) migrate one after
the other. It must be held until the migrations' COMMIT: a lock given back earlier lets the next worker look
before the tables are committed, find none and try to create them again.
"""

from alembic import context
from sqlalchemy import text

from exprgen_server.models import Base

MIGRATION_LOCK_ID = 5_274_301  # any fixed number, the same in every worker


def run_migrations_online() -> None:
    connection = context.config.attributes["connection"]
    if connection.dialect.name == "postgresql":
        # Freed by the transaction's COMMIT or ROLLBACK; READ COMMITTED then shows the next worker what the
        # last one committed.
        connection.execute(text("SELECT pg_advisory_xact_lock(:id)"), {"id": MIGRATION_LOCK_ID})
    context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


run_migrations_online()
