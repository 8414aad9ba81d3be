"""Alembic's environment: run by `exprgen_server.db.migrate()` with the server's own connection.

On PostgreSQL an advisory lock makes concurrent starts (several workers) migrate one after the other.
"""

from alembic import context
from sqlalchemy import text

from exprgen_server.models import Base

MIGRATION_LOCK_ID = 5_274_301  # any fixed number, the same in every worker


def run_migrations_online() -> None:
    connection = context.config.attributes["connection"]
    postgres = connection.dialect.name == "postgresql"
    if postgres:
        connection.execute(text("SELECT pg_advisory_lock(:id)"), {"id": MIGRATION_LOCK_ID})
    try:
        context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
        with context.begin_transaction():
            context.run_migrations()
    finally:
        if postgres:
            connection.execute(text("SELECT pg_advisory_unlock(:id)"), {"id": MIGRATION_LOCK_ID})


run_migrations_online()
