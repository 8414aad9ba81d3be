"""The server's settings: one class, read from the environment, cached by `get_settings()`."""

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from exprgen.paths import MODELS_DIR, REPO_ROOT, WEB_DIST_DIR

DEFAULT_DATABASE_PATH = REPO_ROOT / "var" / "exprgen.sqlite3"


class Settings(BaseSettings):
    """Everything the server can be told. Environment variables are named in each field's alias.

    Fields can also be given by name (`Settings(models_dir=...)`), which tests do.
    """

    model_config = SettingsConfigDict(populate_by_name=True, extra="ignore", frozen=True)

    host: str = Field("127.0.0.1", validation_alias="HOST")
    port: int = Field(8000, ge=0, le=65535, validation_alias="PORT")
    models_dir: Path = Field(MODELS_DIR, validation_alias="EXPRGEN_MODELS_DIR")
    web_dist_dir: Path = Field(WEB_DIST_DIR, validation_alias="EXPRGEN_WEB_DIST_DIR")
    database_url: str = Field(f"sqlite:///{DEFAULT_DATABASE_PATH}", validation_alias="DATABASE_URL")
    environment: Literal["development", "production"] = Field("development", validation_alias="EXPRGEN_ENV")


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
