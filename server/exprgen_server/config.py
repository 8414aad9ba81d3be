"""The server's settings: one class, read from the environment, cached by `get_settings()`."""

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from exprgen_core.paths import MODELS_DIR, REPO_ROOT, WEB_DIST_DIR

DEFAULT_DATABASE_PATH = REPO_ROOT / "var" / "exprgen.sqlite3"
DEFAULT_MODELS_ENCODED_DIR = REPO_ROOT / "var" / "encoded-models"
MIN_ADMIN_TOKEN_LENGTH = 24


class Settings(BaseSettings):
    """Everything the server can be told. Environment variables are named in each field's alias.

    Fields can also be given by name (`Settings(models_dir=...)`), which tests do.
    """

    model_config = SettingsConfigDict(populate_by_name=True, extra="ignore", frozen=True)

    host: str = Field("127.0.0.1", validation_alias="HOST")
    port: int = Field(8000, ge=0, le=65535, validation_alias="PORT")
    models_dir: Path = Field(MODELS_DIR, validation_alias="EXPRGEN_MODELS_DIR")
    web_dist_dir: Path = Field(WEB_DIST_DIR, validation_alias="EXPRGEN_WEB_DIST_DIR")
    # The models' brotli and gzip variants, named by content hash (static.StaticFolder's `encoded_dir`): the
    # set-up writes them, so that models/ holds only what is committed.
    models_encoded_dir: Path = Field(DEFAULT_MODELS_ENCODED_DIR, validation_alias="EXPRGEN_MODELS_ENCODED_DIR")
    database_url: str = Field(f"sqlite:///{DEFAULT_DATABASE_PATH}", validation_alias="DATABASE_URL")
    # SQLite only: "full" (an acknowledged answer survives a power cut) or "normal" (it survives the server being
    # killed, not a power cut); db.create_db_engine says what each keeps and costs.
    sqlite_synchronous: Literal["normal", "full"] = Field("full", validation_alias="EXPRGEN_SQLITE_SYNCHRONOUS")
    environment: Literal["development", "production"] = Field("development", validation_alias="EXPRGEN_ENV")
    # The admin API's bearer token. Empty (the default) disables the admin API; production refuses to start
    # without one of at least MIN_ADMIN_TOKEN_LENGTH characters.
    admin_token: SecretStr = Field(SecretStr(""), validation_alias="EXPRGEN_ADMIN_TOKEN")
    upload_max_bytes: int = Field(8 * 1024 * 1024, gt=0, validation_alias="EXPRGEN_UPLOAD_MAX_BYTES")
    # Every other request body (JSON): a rater's is well under a kilobyte, a study's settings a few.
    json_max_bytes: int = Field(64 * 1024, gt=0, validation_alias="EXPRGEN_JSON_MAX_BYTES")
    upload_max_pixels: int = Field(4096 * 4096, gt=0, validation_alias="EXPRGEN_UPLOAD_MAX_PIXELS")
    rater_requests_per_minute: int = Field(240, gt=0, validation_alias="EXPRGEN_RATER_REQUESTS_PER_MINUTE")
    # New rater sessions one address may start (a burst of this many, then this many a minute): a shared lab
    # or campus address stays well under it, a script creating sessions does not.
    session_starts_per_ip_per_minute: int = Field(
        20, gt=0, validation_alias="EXPRGEN_SESSION_STARTS_PER_IP_PER_MINUTE")
    # Requests with a rater token that matches no rater one address may send (a burst of this many, then this
    # many a minute), after which all its rater requests are refused (by a server that has seen that, before
    # their token is looked up). A real rater sends one only when their session was deleted, and their page
    # then stops; a lab of raters behind one address whose sessions were all deleted stays under it, a script
    # trying tokens does not.
    unknown_tokens_per_ip_per_minute: int = Field(
        30, gt=0, validation_alias="EXPRGEN_UNKNOWN_TOKENS_PER_IP_PER_MINUTE")
    # The reverse proxies whose X-Forwarded-For (and -Proto) is believed: their addresses, comma-separated, or
    # "*". Empty (the default): nobody's, and a rater's address is the connection's, so no header a client
    # writes changes whose limit a request counts against.
    trusted_proxies: str = Field("", validation_alias="EXPRGEN_TRUSTED_PROXIES")

    # Threads per server process that run the endpoints' blocking work (database, image checks). One: a request
    # then runs to its end without sibling threads competing for the GIL, which would make the one holding
    # SQLite's write lock or a PostgreSQL row lock take several times longer to let go of it; run one process
    # per core (`--workers`) for more at once. An upload's images are checked on threads of their own
    # (main.UPLOAD_CHECK_THREADS); an admin's export holds the thread while it runs.
    # benchmarks/ratings_load.py --raters 500 --workers 2 (docs/rating-server.md): p99 21-78 ms on SQLite and
    # 22-252 ms on PostgreSQL with 1 thread, 40-177 and 48-336 ms with 2, 231-308 and 54-306 ms with 4; one
    # process with Starlette's 40 threads 0.26-1.4 s.
    worker_threads: int = Field(1, ge=1, le=256, validation_alias="EXPRGEN_WORKER_THREADS")

    @model_validator(mode="after")
    def _production_needs_an_admin_token(self) -> "Settings":
        if self.environment == "production" and len(self.admin_token.get_secret_value()) < MIN_ADMIN_TOKEN_LENGTH:
            raise ValueError(
                f"EXPRGEN_ENV=production needs EXPRGEN_ADMIN_TOKEN set to a secret of at least "
                f"{MIN_ADMIN_TOKEN_LENGTH} characters (for example `python -c 'import secrets; "
                f"print(secrets.token_urlsafe(32))'`)"
            )
        return self


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
