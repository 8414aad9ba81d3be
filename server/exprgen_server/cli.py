"""`exprgen serve`: run the web server (the app, `models/`, the API) with uvicorn."""

import argparse

from exprgen.errors import UserError


def add_serve_command(subparsers) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="serve the web app, models/ and the API",
        description="Serve the built web app (web/dist), models/ and the API. "
        "Defaults come from HOST, PORT and DATABASE_URL.",
    )
    parser.add_argument("--host", default=None, help="address to listen on (default: $HOST or 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="port to listen on (default: $PORT or 8000)")
    parser.set_defaults(run=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from exprgen_server.config import Settings
    from exprgen_server.main import create_app

    try:
        settings = Settings()
    except ValidationError as error:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc']))}: {e['msg']}" if e["loc"] else e["msg"].removeprefix("Value error, ")
            for e in error.errors()
        )
        raise UserError(f"bad server setting in the environment ({problems})") from None
    overrides = {key: value for key, value in (("host", args.host), ("port", args.port)) if value is not None}
    if "port" in overrides and not 0 <= overrides["port"] <= 65535:
        raise UserError(f"--port {args.port} is not a port number (0-65535)")
    settings = settings.model_copy(update=overrides)
    if not settings.web_dist_dir.is_dir():
        print(f"exprgen serve: {settings.web_dist_dir} is missing, so / answers 503; `npm start` builds it.")
    app = create_app(settings)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="info")
    return 0
