"""Assembles the app: the API routers under `/api/`, then `models/` at `/models/`, then the web app at `/`."""

from contextlib import asynccontextmanager

from fastapi import FastAPI

from exprgen_server.config import Settings, get_settings
from exprgen_server.db import create_db_engine
from exprgen_server.routes import health
from exprgen_server.static import CROSS_ORIGIN_ISOLATION, StaticFolder

NOT_BUILT = "The web app is not built (no {dist}). Run `npm start`, which builds it and starts the server."


def create_app(settings: Settings) -> FastAPI:
    engine = create_db_engine(settings.database_url)

    @asynccontextmanager
    async def lifespan(_app: FastAPI):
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

    app.include_router(health.router, prefix="/api")

    models = StaticFolder(
        settings.models_dir,
        headers={"Cross-Origin-Resource-Policy": "cross-origin"},
        cors=True,
        missing_message=f"No models folder at {settings.models_dir}.",
    )
    web = StaticFolder(
        settings.web_dist_dir,
        headers=CROSS_ORIGIN_ISOLATION,
        immutable_dirs=("assets",),
        html=True,
        missing_message=NOT_BUILT.format(dist=settings.web_dist_dir),
    )
    app.mount("/models", models, name="models")
    app.mount("/", web, name="web")
    return app


def __getattr__(name: str):
    """`exprgen_server.main:app` for uvicorn, built on first use (importing this module stays cheap)."""
    if name == "app":
        return create_app(get_settings())
    raise AttributeError(name)
