"""`exprgen serve`: run the web server (the app, `models/`, the API) with uvicorn; `exprgen db upgrade`: bring
the database to the newest migration without starting the server.

    exprgen serve --port 8000
    DATABASE_URL=postgresql://exprgen@db/exprgen exprgen db upgrade
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from exprgen_core.errors import UserError

if TYPE_CHECKING:
    from sqlalchemy import Engine

    from exprgen_server.config import Settings


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Register `serve` and `db` (the `exprgen.commands` entry point that exprgen_core.cli loads)."""
    add_serve_command(commands)
    add_db_command(commands)


def add_serve_command(subparsers) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="serve the web app, models/ and the API",
        description="Serve the built web app (web/dist), models/ and the API. "
        "Defaults come from HOST, PORT and DATABASE_URL.",
    )
    parser.add_argument("--host", default=None, help="address to listen on (default: $HOST or 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="port to listen on (default: $PORT or 8000)")
    parser.add_argument("--workers", type=int, default=1,
                        help="server processes sharing the port and the database, SQLite or PostgreSQL (default 1; "
                        "one per core serves the most raters)")
    parser.add_argument("--access-log", action="store_true",
                        help="log every request (off by default: it costs CPU on every answer and records raters' "
                        "addresses; a reverse proxy in front usually keeps its own)")
    parser.set_defaults(run=run_serve)


def add_db_command(subparsers) -> None:
    parser = subparsers.add_parser("db", help="the rating studies' database (DATABASE_URL)",
                                   description="Manage the database that DATABASE_URL names.")
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    upgrade = actions.add_parser("upgrade", help="apply every migration it lacks (the server does it at start too)",
                                 description="Bring the database that DATABASE_URL names to the newest Alembic "
                                 "migration, printing its revision before and after. A database that is "
                                 "already current is left as it is.")
    upgrade.set_defaults(run=run_db_upgrade)


def load_settings() -> Settings:
    """The server's settings from the environment; a bad one is a UserError naming it."""
    from pydantic import ValidationError

    from exprgen_server.config import Settings

    try:
        return Settings()
    except ValidationError as error:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc']))}: {e['msg']}" if e["loc"] else e["msg"].removeprefix("Value error, ")
            for e in error.errors()
        )
        raise UserError(f"bad server setting in the environment ({problems})") from None


def run_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from exprgen_server.main import create_app

    settings = load_settings()
    overrides = {key: value for key, value in (("host", args.host), ("port", args.port)) if value is not None}
    if "port" in overrides and not 0 <= overrides["port"] <= 65535:
        raise UserError(f"--port {args.port} is not a port number (0-65535)")
    if args.workers < 1:
        raise UserError(f"--workers {args.workers}: give 1 or more server processes")
    settings = settings.model_copy(update=overrides)
    if not settings.web_dist_dir.is_dir():
        print(f"exprgen serve: {settings.web_dist_dir} is missing, so / answers 503; `npm start` builds it.")
    # uvicorn believes X-Forwarded-For from 127.0.0.1 unless told otherwise: only from the proxies named here.
    proxies = settings.trusted_proxies.strip()
    options = {"host": settings.host, "port": settings.port, "log_level": "info", "access_log": args.access_log,
               "proxy_headers": bool(proxies), "forwarded_allow_ips": proxies or None}
    if args.workers == 1:
        uvicorn.run(create_app(settings, freeze_after_start=True), **options)
    else:  # each worker process builds the app from the same environment (exprgen_server.main:app)
        uvicorn.run("exprgen_server.main:app", workers=args.workers, **options)
    return 0


def run_db_upgrade(_args: argparse.Namespace) -> int:
    from sqlalchemy import make_url
    from sqlalchemy.exc import ArgumentError, SQLAlchemyError

    from exprgen_server.db import create_db_engine, migrate

    settings = load_settings()
    try:
        shown = make_url(settings.database_url).render_as_string(hide_password=True)
        engine = create_db_engine(settings.database_url, settings.sqlite_synchronous)
    except (ArgumentError, ImportError) as error:
        raise UserError(f"DATABASE_URL is not a database URL this server can use ({error})") from None
    try:
        before = current_revision(engine)
        head = newest_revision()
        if before == head:
            print(f"{shown}: already at the newest revision, {head}")
            return 0
        print(f"{shown}: at revision {before or 'none (no tables yet)'}")
        migrate(engine)
        print(f"{shown}: upgraded to revision {current_revision(engine)}")
    except SQLAlchemyError as error:
        reason = str(getattr(error, "orig", None) or error).strip().splitlines()[0]
        raise UserError(f"cannot upgrade {shown} ({reason}); check DATABASE_URL and that the database "
                        "server is running") from None
    finally:
        engine.dispose()
    return 0


def current_revision(engine: Engine) -> str | None:
    """The migration the database is at (Alembic's `alembic_version`), None before the first."""
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def newest_revision() -> str:
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    from exprgen_server.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    return ScriptDirectory.from_config(config).get_current_head()
