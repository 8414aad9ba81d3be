"""Assembles the app: the API routers under `/api/`, then `models/` at `/models/`, then the web app at `/`."""

import gc
import logging
import re
from contextlib import asynccontextmanager

from anyio import CapacityLimiter, to_thread
from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from sqlalchemy.exc import SQLAlchemyError

from exprgen_server.body_limit import BodyLimit
from exprgen_server.config import Settings, get_settings
from exprgen_server.db import Schema, create_db_engine, create_session_factory
from exprgen_server.deps import rater_routes
from exprgen_server.ratelimit import RateLimits
from exprgen_server.refused_addresses import RefusedAddresses
from exprgen_server.routes import (
    answers,
    exports,
    health,
    raters,
    results,
    sessions,
    stimuli,
    studies,
    tasks,
)
from exprgen_server.routes.unmatched import UnmatchedApi
from exprgen_server.schemas import MAX_RENDERS
from exprgen_server.security_headers import FILE_HEADERS, PAGE_HEADERS, ApiHeaders
from exprgen_server.static import CROSS_ORIGIN_ISOLATION, StaticFolder
from exprgen_server.supervision import die_with_parent
from exprgen_server.validation import validation_error_reply

logger = logging.getLogger("exprgen_server")
UPLOAD_CHECK_THREADS = 2  # the threads that decode uploaded images, apart from the requests' (routes/stimuli.py)
NOT_BUILT = "The web app is not built (no {dist}). Run `npm start`, which builds it and starts the server."


def freeze_startup_objects() -> None:
    """Leave what the process built to start (modules, the app and its routes, SQLAlchemy's and pydantic's
    caches: some 170,000 objects) out of the garbage collector's full passes. Python runs one every so many
    allocations, and over all of them it holds the GIL for about 90 ms, which every request in flight waits out.
    For a process that serves until it ends: what is frozen is never collected."""
    gc.collect()
    gc.freeze()


def create_app(settings: Settings, *, freeze_after_start: bool = False) -> FastAPI:
    """The app over `settings`' database. `freeze_after_start`: for a server process, `freeze_startup_objects`
    once its startup (the migrations included) is done."""
    engine = create_db_engine(settings.database_url, settings.sqlite_synchronous)
    schema = Schema(engine)

    @asynccontextmanager
    async def lifespan(_app: FastAPI):
        # The pool that runs sync endpoints and dependencies (Starlette's run_in_threadpool) is this loop's.
        to_thread.current_default_thread_limiter().total_tokens = settings.worker_threads
        try:
            schema.ensure()
        except (SQLAlchemyError, OSError) as error:
            logger.warning("database not migrated at start (%s); retrying at the first request", error)
        if freeze_after_start:
            freeze_startup_objects()
        yield
        engine.dispose()

    production = settings.environment == "production"
    app = FastAPI(
        title="ExprGen",
        lifespan=lifespan,
        docs_url=None if production else "/api/docs",
        redoc_url=None,
        openapi_url=None if production else "/api/openapi.json",
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.schema = schema
    app.state.session_factory = create_session_factory(engine)
    app.state.rate_limits = RateLimits(settings)
    app.state.upload_checks = CapacityLimiter(UPLOAD_CHECK_THREADS)

    routers = [module.router for module in (tasks, answers, sessions, health, studies, stimuli, exports, results,
                                            raters)]
    for router in routers:
        app.include_router(router, prefix="/api")
    app.add_exception_handler(RequestValidationError, validation_error_reply)
    # Added first, so innermost of these: a body over its cap is still a 413 first, and the refusal gets the
    # API's headers.
    app.add_middleware(RefusedAddresses, limits=app.state.rate_limits, routes=rater_routes(routers, "/api"))
    # JSON bodies are small; the upload route takes the most renders, every image at its cap, plus the form.
    upload_cap = (MAX_RENDERS + 1) * settings.upload_max_bytes + (1 << 20)
    app.add_middleware(BodyLimit, max_bytes=settings.json_max_bytes,
                       routes=(("POST", re.compile(r"^/api/studies/[^/]+/stimuli$"), upload_cap),))
    app.add_middleware(ApiHeaders)

    models = StaticFolder(
        settings.models_dir,
        headers=FILE_HEADERS | {"Cross-Origin-Resource-Policy": "cross-origin"},
        cors=True,
        missing_message=f"No models folder at {settings.models_dir}.",
        encoded_dir=settings.models_encoded_dir,
    )
    # The widget (<exprgen-character>) is loaded by other origins' pages, isolated ones included.
    embed = StaticFolder(
        settings.web_dist_dir / "embed",
        headers=FILE_HEADERS | {"Cross-Origin-Resource-Policy": "cross-origin"},
        cors=True,
        missing_message=NOT_BUILT.format(dist=settings.web_dist_dir),
    )
    web = StaticFolder(
        settings.web_dist_dir,
        headers=CROSS_ORIGIN_ISOLATION | PAGE_HEADERS,
        immutable_dirs=("assets",),
        html=True,
        missing_message=NOT_BUILT.format(dist=settings.web_dist_dir),
    )
    app.mount("/api", UnmatchedApi(app), name="api-unmatched")  # what no router takes, before the static files
    app.mount("/models", models, name="models")
    app.mount("/embed", embed, name="embed")
    app.mount("/", web, name="web")
    return app


def __getattr__(name: str):
    """`exprgen_server.main:app` for uvicorn, built on first use (importing this module stays cheap)."""
    if name == "app":
        die_with_parent()  # a worker of `exprgen serve --workers N`: not one that outlives its supervisor
        return create_app(get_settings(), freeze_after_start=True)
    raise AttributeError(name)
