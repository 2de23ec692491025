"""The bind filter's parameters, as the pipeline uses them (from :class:`OrganicSettings`)."""

from __future__ import annotations

from dataclasses import dataclass

from oil.organic.bind_filter import BindFilter
from server.settings import OrganicSettings, SettingsError


@dataclass(frozen=True)
class OrganicConfig:
    """Filter parameters: the thesis's d*, radius and re-examination bound (§3.2), with the
    contrast method by default (``method="thesis"`` for Algorithm 2 as written).

    The bounds beyond the thesis (``local_binds``, ``support_fraction``,
    ``max_space_binds``, ``context_per_floor``) keep per-bind work bounded; their values
    are measured in docs/organic-service.md.
    """

    method: str = "contrast"  # "thesis" = Algorithm 2 as written (see docs/organic-service.md)
    d_star: float = 12.0  # §3.2.2, equal priors
    radius: float = 20.0  # neighbours: same floor within this many metres, or by portal
    margin: float = 3.0  # contrast method, dB (oil.organic.bind_filter default)
    max_reexamine: int = 8
    enabled: bool = True
    #: Neighbours' accepted binds used per neighbour (most recent first), to bound the work.
    max_neighbour_binds: int = 20
    #: Contrast context: accepted binds of the whole building, at most this many (most
    #: recent) per floor, so wrong-floor binds are caught and per-bind work stays bounded.
    context_per_floor: int = 200
    #: Contrast method: *local* = the space's binds plus the nearest neighbours' accepted
    #: binds until this many (``BindFilter(local_binds=K)``; beyond the thesis); None: all.
    local_binds: int | None = 24
    #: Contrast method: a bind's match is its k-th nearest, k = 1 + floor(f * n) in a space
    #: of n binds (``BindFilter(support_fraction=f)``; beyond the thesis).
    support_fraction: float = 0.025
    #: The filter decides a space's newest binds, at most this many (older ones keep their
    #: status; beyond the thesis): one examination of n binds is O(n^2).
    max_space_binds: int = 50
    #: Contrast method: the per-neighbour support ratio's quantile q
    #: (``BindFilter(neighbour_support=q)``; beyond the thesis); None: off.
    neighbour_support: float | None = 0.2
    #: ... used where the space and the neighbour hold at least this many binds.
    neighbour_min_binds: int = 20
    #: ... and only to binds their space supports this many dB worse than its median bind
    #: (``BindFilter(neighbour_outlier=t)``); None: to every bind.
    neighbour_outlier: float | None = 3.0

    @classmethod
    def from_settings(cls, s: OrganicSettings) -> OrganicConfig:
        return cls(
            method=s.method,
            d_star=s.d_star,
            radius=s.radius,
            margin=s.margin,
            max_reexamine=s.max_reexamine,
            enabled=s.enabled,
            context_per_floor=s.context_per_floor,
            local_binds=s.local_binds,
            support_fraction=s.support_fraction,
            max_space_binds=s.max_space_binds,
            neighbour_support=s.neighbour_support,
            neighbour_min_binds=s.neighbour_min_binds,
            neighbour_outlier=s.neighbour_outlier,
        )

    def bind_filter(self) -> BindFilter:
        return BindFilter(
            d_star=self.d_star,
            radius=self.radius,
            method=self.method,
            margin=self.margin,
            max_reexamine=self.max_reexamine,
            local_binds=self.local_binds,
            support_fraction=self.support_fraction,
            neighbour_support=self.neighbour_support,
            neighbour_min_binds=self.neighbour_min_binds,
            neighbour_outlier=self.neighbour_outlier,
        )


def check_filter_settings(organic: OrganicSettings) -> None:
    """Build the bind filter once from ``organic``, so that a combination of OIL_FILTER_*
    values the filter refuses fails at start (one line), not on every bind."""
    try:
        OrganicConfig.from_settings(organic).bind_filter()
    except (TypeError, ValueError) as exc:
        raise SettingsError(f"invalid OIL_FILTER_* settings: {exc}") from None
