"""Server settings: one pydantic-settings class, read from ``OIL_*`` environment variables."""

from __future__ import annotations

from functools import lru_cache

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Configuration of the OIL service (each field is the env variable ``OIL_<NAME>``)."""

    model_config = SettingsConfigDict(env_prefix="OIL_", extra="ignore")

    database_url: str = Field(
        default="sqlite:///./oil.db",
        description="SQLAlchemy URL; SQLite file (default) or postgresql+psycopg://...",
    )
    max_body_bytes: int = Field(
        default=16 * 1024 * 1024, ge=1, description="Largest request body accepted (413 beyond)."
    )
    max_bind_seconds: float = Field(
        default=3600.0, gt=0, description="Longest bind interval [start, end] accepted."
    )
    sqlite_busy_timeout_ms: int = Field(default=10_000, ge=0)
    migrate_on_start: bool = Field(
        default=True, description="Run Alembic upgrade to head when the app starts."
    )


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment."""
    return Settings()
