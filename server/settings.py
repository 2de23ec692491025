"""Server settings: every ``OIL_*`` variable the server reads, read once, here.

:class:`Settings` is built once (``create_app`` or the CLI) and passed down; nothing in
``server/`` reads the environment elsewhere. The bind filter's parameters are a nested
group, :class:`OrganicSettings` (``OIL_FILTER_*``).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

_OFF = ("0", "none", "off", "false", "no")


class OrganicSettings(BaseSettings):
    """The erroneous-bind filter and its accepted-bind cache (``OIL_FILTER_<NAME>``).

    Defaults: the thesis's d* and radius (§3.2), the contrast method and the measured
    bounds of docs/organic-service.md.
    """

    model_config = SettingsConfigDict(env_prefix="OIL_FILTER_", extra="ignore", frozen=True)

    method: Literal["thesis", "contrast"] = Field(
        default="contrast", description="thesis: Algorithm 2 as written; contrast: the default"
    )
    d_star: float = Field(default=12.0, gt=0, description="§3.2.2 cut-off, dB (equal priors)")
    radius: float = Field(default=20.0, gt=0, description="neighbours within this many metres")
    margin: float = Field(default=3.0, description="contrast method margin, dB")
    max_reexamine: int = Field(default=8, ge=0, description="neighbours re-examined per bind")
    enabled: bool = Field(default=True, description="false: every bind is accepted")
    context_per_floor: int = Field(default=200, ge=0)
    local_binds: int | None = Field(
        default=24, description="contrast method's K; 0/none/off: every neighbour in radius"
    )
    support_fraction: float = Field(default=0.025, ge=0)
    max_space_binds: int = Field(default=50, ge=1)
    neighbour_support: float | None = Field(
        default=0.2,
        description="contrast method: per-neighbour support quantile; none/off: no ratio",
    )
    neighbour_min_binds: int = Field(default=10, ge=1)
    cache: bool = Field(default=True, description="the per-process accepted-bind cache")
    cache_max_binds: int = Field(
        default=200_000, ge=0, description="buildings with more accepted binds: from SQL"
    )

    @field_validator("local_binds", mode="before")
    @classmethod
    def _local_binds(cls, raw: object) -> object:
        """``0``/``none``/``off`` switch the neighbourhood bound off (None)."""
        if isinstance(raw, str):
            if not raw.strip():
                return 24
            if raw.strip().lower() in _OFF:
                return None
            raw = int(raw)
        if raw == 0:
            return None
        if isinstance(raw, int) and raw < 1:
            raise ValueError(f"OIL_FILTER_LOCAL_BINDS must be >= 1 (or 0/none: off), got {raw}")
        return raw

    @field_validator("neighbour_support", mode="before")
    @classmethod
    def _neighbour_support(cls, raw: object) -> object:
        """``none``/``off`` switch the per-neighbour ratio off (None); else in [0, 1)."""
        if isinstance(raw, str) and raw.strip().lower() in ("none", "off", ""):
            return None
        if raw is not None and not 0 <= float(raw) < 1:  # type: ignore[arg-type]
            raise ValueError(f"OIL_FILTER_NEIGHBOUR_SUPPORT must be in [0, 1), got {raw}")
        return raw


class Settings(BaseSettings):
    """Configuration of the OIL service (each field is the env variable ``OIL_<NAME>``)."""

    model_config = SettingsConfigDict(env_prefix="OIL_", extra="ignore", frozen=True)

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
    derived_state: bool = Field(
        default=True,
        description="False: storage alone, no bind pipeline and no route networks "
        "(a benchmark baseline).",
    )
    organic: OrganicSettings = Field(default_factory=OrganicSettings)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment."""
    return Settings()
