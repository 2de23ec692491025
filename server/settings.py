"""Server settings: every ``OIL_*`` variable the server reads, read once, here.

:class:`Settings` is built once (``create_app`` or the CLI) and passed down; nothing in
``server/`` reads the environment elsewhere. The bind filter's parameters are a nested
group, :class:`OrganicSettings` (``OIL_FILTER_*``), and so are the cell fingerprints'
parameters, :class:`CellSettings` (``OIL_CELLS_*``).
"""

from __future__ import annotations

import re
from datetime import UTC, datetime, timedelta
from functools import lru_cache
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

_OFF = ("0", "none", "off", "false", "no")
_URL_FORMS = "sqlite:///PATH or postgresql+psycopg://USER:PASSWORD@HOST:PORT/NAME"


#: A duration as the token commands take it: a whole number and one unit (s, m, h, d).
_DURATION = re.compile(r"(\d{1,15})([smhd])")
_UNIT_SECONDS = {"s": 1, "m": 60, "h": 3600, "d": 86400}
#: The longest token lifetime accepted (beyond it, "never" says what is meant).
MAX_DURATION = timedelta(days=36600)
#: The words that mean "no expiry".
NEVER = ("never", "none", "off", "0")


def parse_duration(text: str) -> timedelta | None:
    """``"90d"`` → 90 days; units ``s``, ``m``, ``h``, ``d``; ``never``/``none``/``off``/
    ``0`` → None (no expiry). ``ValueError`` with the accepted forms otherwise.

    Examples
    --------
    >>> parse_duration("90d"), parse_duration("15m"), parse_duration("never")
    (datetime.timedelta(days=90), datetime.timedelta(seconds=900), None)
    """
    raw = text.strip().lower()
    if raw in NEVER:
        return None
    m = _DURATION.fullmatch(raw)
    if m is None:
        raise ValueError(
            f"not a duration: {text!r}; use a whole number and a unit s, m, h or d "
            "(e.g. 90d, 12h, 30m) or 'never'"
        )
    seconds = int(m.group(1)) * _UNIT_SECONDS[m.group(2)]
    if not seconds:
        raise ValueError(f"duration {text!r} is zero; use a positive one, or 'never'")
    if seconds > MAX_DURATION.total_seconds():  # (before timedelta: it would overflow)
        raise ValueError(f"duration {text!r} is longer than {MAX_DURATION.days} days; use 'never'")
    return timedelta(seconds=seconds)


class OrganicSettings(BaseSettings):
    """The erroneous-bind filter and its accepted-bind cache (``OIL_FILTER_<NAME>``).

    Defaults: the thesis's d* and radius (§3.2), the contrast method and the measured
    bounds of docs/organic-service.md.
    """

    model_config = SettingsConfigDict(
        env_prefix="OIL_FILTER_", extra="ignore", frozen=True, allow_inf_nan=False
    )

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
    neighbour_min_binds: int = Field(default=20, ge=1)
    neighbour_outlier: float | None = Field(
        default=3.0,
        ge=0,
        description="ratio only for binds this many dB below the space's median; none: all",
    )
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

    @field_validator("neighbour_outlier", mode="before")
    @classmethod
    def _neighbour_outlier(cls, raw: object) -> object:
        """``none``/``off`` apply the per-neighbour ratio to every bind (None)."""
        if isinstance(raw, str) and raw.strip().lower() in ("none", "off"):
            return None
        return 3.0 if isinstance(raw, str) and not raw.strip() else raw

    @field_validator("neighbour_support", mode="before")
    @classmethod
    def _neighbour_support(cls, raw: object) -> object:
        """``none``/``off`` switch the per-neighbour ratio off (None); else in [0, 1)."""
        if isinstance(raw, str) and raw.strip().lower() in ("none", "off", ""):
            return None
        if raw is not None and not 0 <= float(raw) < 1:  # type: ignore[arg-type]
            raise ValueError(f"OIL_FILTER_NEIGHBOUR_SUPPORT must be in [0, 1), got {raw}")
        return raw


class CellSettings(BaseSettings):
    """Per-cell fingerprints from survey walks (``OIL_CELLS_<NAME>``, issue 13 §3).

    Defaults: those of ``oil.eval.mall.MallConfig``, measured on the mall (docs/mall.md).
    """

    model_config = SettingsConfigDict(
        env_prefix="OIL_CELLS_", extra="ignore", frozen=True, allow_inf_nan=False
    )

    spacing: float = Field(default=1.5, gt=0.1, le=50, description="the cell grid step, m")
    radius: float = Field(
        default=6.0, ge=0, le=100, description="cells lie within this distance of a route edge, m"
    )
    bandwidth: float = Field(default=1.5, gt=0, le=50, description="fingerprint kernel, m")
    prior_weight: float = Field(
        default=0.05, ge=0, le=1e6, description="m-estimate weight of the floor's mean scan"
    )
    prior: Literal["floor_mean", "path_loss"] = Field(
        default="floor_mean",
        description="what a cell is shrunk towards: the floor's mean scan, or each AP's "
        "log-distance model fitted to the survey (oil.fingerprint.path_loss)",
    )
    path_loss_weight: float = Field(
        default=0.5, ge=0, description="the m-estimate's weight with prior=path_loss"
    )
    max_age: float = Field(
        default=8.0, gt=0, description="readings older than this at scan time are dropped, s"
    )
    min_readings: int = Field(default=5, ge=1, description="APs heard fewer times are dropped")
    waypoint_margin: float = Field(
        default=5.0, ge=0, description="waypoints may lie this far outside the floor's extent, m"
    )
    wire_step: float = Field(
        default=0.1,
        ge=0.01,
        le=5.0,
        description="the compact wire form's quantum of the cells' local means, dB",
    )
    background: bool = Field(
        default=True,
        description="rebuild stale floors in a background thread of each app (off: none "
        "runs; a floor is built only by `drain` in tests and tools)",
    )
    process: bool = Field(
        default=True,
        description="run each build in a child process of the app's (its own interpreter "
        "and GIL: the build's Python work does not slow the requests); off, or with an "
        "in-memory SQLite database, in the builder's thread",
    )
    process_nice: int = Field(
        default=10,
        ge=0,
        le=19,
        description="the child process's niceness above the app's (a build is background "
        "work: on a busy machine the requests get the CPU first)",
    )
    build_delay: float = Field(
        default=2.0,
        ge=0,
        le=600,
        description="build once no survey was committed for this long (a burst coalesces "
        "into one build), s",
    )
    build_max_delay: float = Field(
        default=30.0,
        ge=0,
        le=3600,
        description="but wait at most this long after the first commit of a burst, s",
    )
    poll_seconds: float = Field(
        default=10.0,
        gt=0,
        le=3600,
        description="the builder also looks for stale floors this often (other processes' "
        "commits, a crash before the build), s",
    )
    lease_seconds: float = Field(
        default=600.0,
        gt=0,
        le=86400,
        description="a build's claim on a floor expires after this long (a crashed builder's "
        "floor is then taken over), s",
    )


class Settings(BaseSettings):
    """Configuration of the OIL service (each field is the env variable ``OIL_<NAME>``)."""

    # ``nan``/``inf`` are refused in every group (``1e400`` parses as ``inf``): a NaN
    # margin rejected every bind, an infinite lease or build budget raised on each use.
    model_config = SettingsConfigDict(
        env_prefix="OIL_", extra="ignore", frozen=True, allow_inf_nan=False
    )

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
    position_retention_hours: float = Field(
        default=24.0,
        gt=0,
        le=24 * 366,
        description="Positions (personal data) older than this are purged and never served.",
    )
    max_clock_skew: float = Field(
        default=300.0,
        ge=0,
        le=7 * 86400,
        description="device times (binds, scans, surveys, positions) more than this many "
        "seconds ahead of the server's clock: 422",
    )
    earliest_time: datetime = Field(
        default=datetime(2000, 1, 1, tzinfo=UTC),
        description="device times before this (ISO 8601, UTC if naive): 422 (a reset clock)",
    )
    organic: OrganicSettings = Field(default_factory=OrganicSettings)
    cells: CellSettings = Field(default_factory=CellSettings)
    # Timeouts and budgets (docs/operations.md): every wait on the database, and every
    # request, is bounded; a loss of the database is a 503 with Retry-After, not a hang.
    db_connect_timeout: float = Field(
        default=5.0, gt=0, le=600, description="seconds to open a database connection"
    )
    db_statement_timeout: float = Field(
        default=30.0, ge=0, le=3600, description="PostgreSQL statement_timeout, s (0: none)"
    )
    db_pool_timeout: float = Field(
        default=5.0, gt=0, le=600, description="seconds to wait for a pooled connection"
    )
    db_start_timeout: float = Field(
        default=15.0, ge=0, le=3600, description="`oil serve` waits this long for the database"
    )
    request_timeout: float = Field(
        default=30.0, ge=0, le=3600, description="a request not answered by then: 503 (0: none)"
    )
    body_read_timeout: float = Field(
        default=15.0, gt=0, le=3600, description="seconds between body bytes before a 408"
    )
    shutdown_timeout: float = Field(
        default=10.0, ge=0, le=3600, description="graceful shutdown: seconds before abandoning"
    )
    plan_max_coordinate: float = Field(
        default=10_000_000.0, gt=0, description="floor-plan coordinates beyond +-this (m): 422"
    )
    plan_max_extent: float = Field(
        default=5_000.0, gt=0, description="a floor wider or deeper than this (m): 422"
    )
    plan_max_vertices: int = Field(
        default=2_000_000, ge=1, description="floor-plan vertices (all polygons) at most"
    )
    route_build_seconds: float = Field(
        default=120.0, gt=0, le=3600, description="route-network build budget per import, s"
    )
    route_build_memory_mb: int = Field(
        default=2048, ge=64, description="route-network build budget per import, MiB"
    )
    route_build_isolate_vertices: int = Field(
        default=5_000,
        ge=0,
        description="plans with this many vertices build their routes in a child process "
        "under the budget (smaller ones in the request's thread)",
    )
    workers: int = Field(default=1, ge=1, le=256, description="`oil serve` worker processes")
    log_format: Literal["text", "json"] = Field(
        default="text", description="json: one JSON object per line (request id, status...)"
    )
    log_level: Literal["critical", "error", "warning", "info", "debug"] = Field(
        default="info", description="`oil serve --log-level` hands it to its workers"
    )
    metrics: bool = Field(default=True, description="serve Prometheus metrics at /metrics")
    token_ttl: timedelta | None = Field(
        default=None,
        description="lifetime of a token made without --expires-in (90d, 12h, 30m, 45s; "
        "none/never: tokens never expire)",
    )
    token_touch_seconds: float = Field(
        default=300.0,
        ge=0,
        le=86400,
        description="a token's last use is recorded at most once per this many seconds "
        "(0: on every request, a write each)",
    )

    @field_validator("database_url")
    @classmethod
    def _database_url(cls, raw: str) -> str:
        """A URL SQLAlchemy parses, of a back end OIL runs on, whose driver is installed
        (else a one-line error at start, not a traceback from the first connection)."""
        from sqlalchemy.engine import make_url
        from sqlalchemy.exc import ArgumentError, NoSuchModuleError

        try:
            url = make_url(raw)
        except ArgumentError:
            raise ValueError(f"not a database URL; use {_URL_FORMS}") from None
        if url.get_backend_name() not in ("sqlite", "postgresql"):
            raise ValueError(f"unsupported database {url.get_backend_name()!r}; use {_URL_FORMS}")
        try:
            url.get_dialect().import_dbapi()
        except (NoSuchModuleError, ImportError) as exc:
            raise ValueError(f"no driver {url.drivername!r} ({exc}); use {_URL_FORMS}") from None
        return raw

    @field_validator("token_ttl", mode="before")
    @classmethod
    def _token_ttl(cls, raw: object) -> object:
        """A duration of :func:`parse_duration` (``90d``); empty or ``never``: None."""
        if isinstance(raw, str):
            return parse_duration(raw) if raw.strip() else None
        return raw

    @field_validator("token_ttl")
    @classmethod
    def _token_ttl_positive(cls, value: timedelta | None) -> timedelta | None:
        if value is not None and not timedelta(0) < value <= MAX_DURATION:
            raise ValueError(f"must be positive and at most {MAX_DURATION.days} days")
        return value

    @field_validator("earliest_time")
    @classmethod
    def _earliest_time(cls, value: datetime) -> datetime:
        """In UTC (a naive time is taken as UTC, as device times are)."""
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class SettingsError(ValueError):
    """A setting that does not validate: a one-line message naming the variable
    (``variable``: its name, e.g. ``OIL_DATABASE_URL``)."""

    def __init__(self, message: str, variable: str = "") -> None:
        super().__init__(message)
        self.variable = variable


def _variable(title: str, loc: tuple[Any, ...]) -> str:
    parts = [str(p) for p in loc if not isinstance(p, int)]
    if title == "OrganicSettings" or (parts and parts[0] == "organic"):
        parts = parts[1:] if parts and parts[0] == "organic" else parts
        return "OIL_FILTER_" + "_".join(parts).upper()
    if title == "CellSettings" or (parts and parts[0] == "cells"):
        parts = parts[1:] if parts and parts[0] == "cells" else parts
        return "OIL_CELLS_" + "_".join(parts).upper()
    return "OIL_" + "_".join(parts).upper()


def settings_error(exc: ValidationError) -> SettingsError:
    """The first error of ``exc`` as ``OIL_NAME=value: reason`` (one line)."""
    err = exc.errors()[0]
    name = _variable(exc.title, tuple(err.get("loc", ())))
    value = err.get("input")
    if name == "OIL_DATABASE_URL" and isinstance(value, str):
        value = re.sub(r"(://[^:/@]*):[^@]*@", r"\1:***@", value)  # never print a password
    shown = f"={value!r}" if isinstance(value, str | int | float) else ""
    reason = str(err.get("msg", "invalid")).splitlines()[0].removeprefix("Value error, ")
    more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
    return SettingsError(f"invalid setting {name}{shown}: {reason}{more}", variable=name)


def load_settings(**overrides: Any) -> Settings:
    """Settings from the environment (and ``overrides``), every field validated now;
    :class:`SettingsError` with a one-line message naming the variable otherwise."""
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        raise settings_error(exc) from None
    return settings


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment (validated: see
    :func:`load_settings`)."""
    return load_settings()
