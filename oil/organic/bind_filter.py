"""Erroneous-bind filter (thesis §3.2, Algorithm 2) and a contrastive refinement.

``method="thesis"`` is Algorithm 2 as written: the binds of a space are clustered
agglomeratively with average linkage (Eq. 3.3) over the normalised signal distance
(Eq. 3.2) with cut-off ``d_star``; if several clusters remain, the accepted one is the
cluster closest to the neighbours' accepted clusters (Eq. 3.4).

``method="contrast"`` (beyond the thesis) asks, for every bind, whether its best match in
signal space *near the claimed space* (the space's other binds and the neighbours' accepted
binds) is about as good as its best match *anywhere* in the building's accepted binds::

    score(b) = min_{c in local} d_s(b, c) - min_{c in context} d_s(b, c)      [dB]

and rejects it when ``score > margin``. The difference cancels what inflates Eq. 3.2 for
every comparison of a bind — its phone's offset, detection threshold and the APs it
happens to hear — which is why a fixed ``d_star`` separates UJIIndoorLoc binds poorly (same-
space pairs are always from different phones there: median 10.7 dB, while pairs 0-5 m apart
but in different spaces are at 16 dB and pairs 80 m+ apart at 20 dB). It also does not
need several binds per space (UJI has about two), only some accepted binds nearby.

``local_binds=K`` (beyond the thesis; off by default) makes *local* density-adaptive: the
space's own binds plus the nearest neighbours' accepted binds, neighbour by neighbour, only
until K binds are gathered. In a sparse database (UJI: ~2 binds a space) that is still the
whole radius; in a dense one only the adjacent rooms, so a bind from a room 10-20 m away —
inside the radius, where a same-floor error usually lands — no longer counts as a local
match (measured in docs/organic.md, Fig. 3-8 on the simulator).

``neighbour_support=q`` (beyond the thesis; off by default in the class) adds, in busy
spaces, a contrast against each neighbouring space on its own — the bind's support inside
its space against its support in the neighbour, a likelihood ratio in signal space::

    s_S(b) = k_S-th smallest d_s(b, c), c in the space's other binds,  k_S = 1 + floor(q n_S)
    s_m(b) = k_m-th smallest d_s(b, c), c in neighbour m's accepted binds, likewise
    ratio(b) = s_S(b) - min_m s_m(b)                                             [dB]

rejected when ``ratio > margin``, only where the space and the neighbour hold at least
``neighbour_min_binds`` (20) binds (so sparse databases such as UJIIndoorLoc, ~2 binds a
space, and the simulator at 8 binds a room, at most 14 with the wrong binds claimed into a
room, are decided by the contrast alone). A quantile rather than the nearest match: in a busy
room a few wrong binds from the same adjacent room match each other closely, but not a
fifth of the room's binds; and against a neighbour's own binds rather than the pooled
context, which a busy neighbour fills with binds as close as the room's own.

``neighbour_outlier=t`` (default 3 dB) confines the ratio to the binds that are outliers of
their own space, ``s_S(b) - median_S s_S > t``: a wrong bind in a busy room is supported by
its room worse than the room's typical bind, while at a few binds a room (the simulator at
8 binds a room, spread by devices over 10-15 dB) a correct bind often matches a neighbour
better than its own, equally spread, room (measured in docs/results.md, "Neighbour support
at 8 binds a room"). None: every bind, the rule as first written.

Binds are kept with their status: the filter only decides, callers store. The incremental
API is :meth:`BindFilter.examine` for one space; :class:`oil.organic.bind_store.BindStore`
keeps the in-process state and does the bounded re-examination of neighbours.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from oil.organic.signal_distance import pairwise_signal_distance

METHODS = ("thesis", "contrast")
THESIS_D_STAR = 12.0  # dB, §3.2.2 (equal priors); 15 dB with the 90 %-correct prior
ACCEPTED = "accepted"
REJECTED = "rejected"


@dataclass(frozen=True)
class Binds:
    """Binds as rows of one signal matrix (columns = a shared AP index).

    Parameters
    ----------
    ids : sequence of hashable
        One id per bind (row).
    vectors : array_like, shape (n_binds, n_aps)
        The binds' signal vectors in dBm (NaN = AP not heard).
    users, devices : tuple, default=()
        Empty, or one entry per bind.
    stats : (ndarray, ndarray) or None, default=None
        ``signal_stats(vectors)``, if already known.

    Examples
    --------
    >>> b = Binds(("a", "b", "c"), [[-50, -80], [-52, -78], [-85, -45]])
    >>> len(b), b.vectors.shape
    (3, (3, 2))
    >>> b.subset(np.array([True, False, True])).ids
    ('a', 'c')
    """

    ids: Sequence[Hashable]
    vectors: np.ndarray
    users: tuple[Hashable, ...] = ()
    devices: tuple[Hashable, ...] = ()
    stats: tuple[np.ndarray, np.ndarray] | None = None  # signal_stats(vectors), if known

    def __post_init__(self) -> None:
        v = np.atleast_2d(np.asarray(self.vectors, dtype=float))
        if len(self.ids) == 0:
            v = v.reshape(0, v.shape[-1])  # keep the AP count of a (0, n) matrix
        object.__setattr__(self, "vectors", v)
        if v.shape[0] != len(self.ids):
            raise ValueError(f"{len(self.ids)} ids but {v.shape[0]} vectors")

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def empty(cls, n_aps: int) -> Binds:
        return cls((), np.empty((0, n_aps)))

    def subset(self, mask: np.ndarray) -> Binds:
        idx = np.flatnonzero(mask)

        def pick(t: Sequence[Any]) -> tuple[Any, ...]:
            return tuple(t[int(i)] for i in idx) if t else ()

        return Binds(pick(self.ids), self.vectors[idx], pick(self.users), pick(self.devices))

    @staticmethod
    def concat(parts: Sequence[Binds], n_aps: int) -> Binds:
        parts = [p for p in parts if len(p)]
        if not parts:
            return Binds.empty(n_aps)
        ids = tuple(i for p in parts for i in p.ids)
        return Binds(ids, np.vstack([p.vectors for p in parts]))


@dataclass(frozen=True)
class Decision:
    """The filter's verdict on all binds of one space.

    Parameters
    ----------
    space : str
    ids : sequence of hashable
        The binds examined.
    accepted : ndarray of bool
        One per bind.
    labels : ndarray of int
        The cluster of each bind (thesis) or 0/1 accepted/rejected (contrast).
    chosen : int or None
        The accepted cluster.
    reason : str
        The branch of Algorithm 2 taken.
    scores : ndarray, optional
        The Eq. 3.4 sum per cluster (thesis) or the contrast score per bind.

    Examples
    --------
    >>> d = Decision("kitchen", ("a", "b"), np.array([True, False]), np.array([0, 1]), 0, "eq3.4")
    >>> d.statuses()
    {'a': 'accepted', 'b': 'rejected'}
    >>> d.to_dict()["clusters"]
    {'a': 0, 'b': 1}
    """

    space: str
    ids: Sequence[Hashable]
    accepted: np.ndarray
    labels: np.ndarray
    chosen: int | None
    reason: str
    scores: np.ndarray = field(default_factory=lambda: np.empty(0))

    def statuses(self) -> dict[Hashable, str]:
        return {
            i: ACCEPTED if a else REJECTED for i, a in zip(self.ids, self.accepted, strict=True)
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "space": self.space,
            "statuses": {str(k): v for k, v in self.statuses().items()},
            "clusters": {str(i): int(c) for i, c in zip(self.ids, self.labels, strict=True)},
            "chosen": self.chosen,
            "reason": self.reason,
            "scores": [float(s) for s in self.scores],
        }


class BindFilter:
    """Erroneous-bind detection for one space at a time.

    Parameters
    ----------
    d_star : float, default=12.0
        Cut-off of the average-linkage clustering in dB (§3.2.2; thesis uses 12 or 15).
    radius : float, default=20.0
        Neighbours: spaces within this distance on the same floor (plus portal-linked ones);
        used by :func:`oil.organic.bind_store.neighbour_graph`.
    method : {"thesis", "contrast"}, default="thesis"
    margin : float, default=3.0
        Contrast method: reject a bind whose best local match is this many dB worse than
        its best match anywhere in the context.
    max_reexamine : int, default=8
        Bound on the neighbours re-examined after a space's accepted set changes.
    local_binds : int or None, default=None
        Contrast method: use only the nearest neighbours (``neighbour_accepted`` is taken in
        its order, nearest first) until the space's other binds plus theirs number at least
        this many; ``None`` uses every neighbour within ``radius``.
    support_fraction : float, default=0.025
        Contrast method (beyond the thesis: evidence weighed by how many binds support
        it): a bind's match is its k-th nearest bind, k = 1 + floor(support_fraction * n)
        in a space of n binds, locally and over local plus context alike. In a busy space
        a few wrong binds from one room that match each other cannot vouch for each other
        (ingestion bench, 6,000 binds: rejection recall 0.70 -> 0.99 at precision 1.00;
        simulator at 40 binds a room: 0.956 / 0.978 -> 0.948 / 0.985, and 0.934 / 0.985 at
        0.05); below 1 / support_fraction binds (40) k is 1, the nearest match. 0: always
        the nearest.
    neighbour_support : float or None, default=None
        Quantile ``q`` of the per-neighbour support ratio (module docstring); None: off.
    neighbour_min_binds : int, default=20
        The ratio applies only where the space and the neighbour hold this many binds.
    neighbour_outlier : float or None, default=3.0
        The ratio applies only to a bind whose own support ``s_S`` is this many dB worse
        than the space's median ``s_S`` (module docstring); None: to every bind.

    Examples
    --------
    Two binds of the kitchen agree with its neighbour's accepted bind, the third does not
    (Algorithm 2: two clusters, Eq. 3.4 picks the one closest to the neighbour):

    >>> binds = Binds(("a", "b", "c"), [[-50, -80], [-52, -78], [-85, -45]])
    >>> neighbours = {"hall": Binds(("n",), [[-51, -79]])}
    >>> d = BindFilter().examine("kitchen", binds, neighbours)
    >>> d.reason, d.statuses()
    ('eq3.4', {'a': 'accepted', 'b': 'accepted', 'c': 'rejected'})
    """

    def __init__(
        self,
        d_star: float = THESIS_D_STAR,
        radius: float = 20.0,
        method: str = "thesis",
        margin: float = 3.0,
        max_reexamine: int = 8,
        local_binds: int | None = None,
        support_fraction: float = 0.025,
        neighbour_support: float | None = None,
        neighbour_min_binds: int = 20,
        neighbour_outlier: float | None = 3.0,
    ) -> None:
        self.d_star = d_star
        self.radius = radius
        self.method = method
        self.margin = margin
        self.max_reexamine = max_reexamine
        self.local_binds = local_binds
        self.support_fraction = support_fraction
        self.neighbour_support = neighbour_support
        self.neighbour_min_binds = neighbour_min_binds
        self.neighbour_outlier = neighbour_outlier

    def _check(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.d_star <= 0 or self.radius < 0 or self.max_reexamine < 0:
            raise ValueError("d_star must be > 0, radius and max_reexamine >= 0")
        if self.local_binds is not None and self.local_binds < 1:
            raise ValueError(f"local_binds must be >= 1 or None, got {self.local_binds}")
        if not 0 <= self.support_fraction < 1:
            raise ValueError(f"support_fraction must be in [0, 1), got {self.support_fraction}")
        q = self.neighbour_support
        if q is not None and not 0 <= q < 1:
            raise ValueError(f"neighbour_support must be in [0, 1) or None, got {q}")
        if self.neighbour_min_binds < 1:
            raise ValueError(f"neighbour_min_binds must be >= 1, got {self.neighbour_min_binds}")
        if self.neighbour_outlier is not None and self.neighbour_outlier < 0:
            t = self.neighbour_outlier
            raise ValueError(f"neighbour_outlier must be >= 0 or None, got {t}")

    # --- Eq. 3.2 + 3.3 -------------------------------------------------------------
    def cluster(self, vectors: np.ndarray) -> np.ndarray:
        """Average-linkage agglomerative clustering (Eq. 3.3) cut at ``d_star``: labels 0..c-1."""
        vectors = np.atleast_2d(vectors)
        if len(vectors) < 2:
            return np.zeros(len(vectors), dtype=int)
        d = pairwise_signal_distance(vectors)
        z = linkage(squareform(d, checks=False), method="average")
        # Merging stops once every inter-cluster linkage is >= d*: keep merges below d*.
        labels = fcluster(z, t=np.nextafter(self.d_star, 0), criterion="distance")
        return np.unique(labels, return_inverse=True)[1].astype(int)

    # --- Algorithm 2 / contrast ----------------------------------------------------
    def examine(
        self,
        space: str,
        binds: Binds,
        neighbour_accepted: Mapping[str, Binds],
        context: Binds | None = None,
    ) -> Decision:
        """Decide the status of every bind of ``space``.

        ``neighbour_accepted`` maps each neighbour to its currently accepted binds (C_m^*);
        ``context`` (contrast method) is the accepted binds of the wider area (floor or
        building) to contrast against; it must not contain the binds of ``space`` itself.
        """
        self._check()
        n = len(binds)
        ones = np.ones(n, dtype=bool)
        zeros = np.zeros(n, dtype=int)
        nbrs = {m: b for m, b in neighbour_accepted.items() if len(b) and m != space}
        if n == 0:
            return Decision(space, (), ones, zeros, None, "empty")
        if self.method == "thesis":
            # Algorithm 2, line 5: one bind or no neighbour information → accept all.
            if n == 1 or not nbrs:
                return Decision(space, binds.ids, ones, zeros, 0, "no-information")
            labels = self.cluster(binds.vectors)
            k = labels.max() + 1
            if k == 1:
                return Decision(space, binds.ids, ones, labels, 0, "one-cluster")
            # Eq. 3.4: the cluster whose summed average linkage to the neighbours'
            # accepted clusters is smallest.
            scores = np.zeros(k)
            for nb in nbrs.values():
                d = pairwise_signal_distance(binds.vectors, nb.vectors).mean(axis=1)
                scores += np.bincount(labels, weights=d, minlength=k) / np.bincount(
                    labels, minlength=k
                )
            chosen = int(np.argmin(scores))
            return Decision(space, binds.ids, labels == chosen, labels, chosen, "eq3.4", scores)
        return self._contrast(space, binds, nbrs, context)

    def _contrast(
        self, space: str, binds: Binds, nbrs: Mapping[str, Binds], context: Binds | None
    ) -> Decision:
        n = len(binds)
        k = binds.vectors.shape[1]
        parts = list(nbrs.values())
        if self.local_binds is not None:
            # density-adaptive neighbourhood: nearest neighbours until K binds are local
            have, near = n - 1, []
            for b in parts:
                if have >= self.local_binds:
                    break
                near.append(b)
                have += len(b)
            parts = near
        local = Binds.concat(parts, k)
        d_own = pairwise_signal_distance(binds.vectors)
        np.fill_diagonal(d_own, np.inf)  # (a bind does not support itself)
        d_local = d_own
        if len(local):
            d_local = np.hstack([d_own, pairwise_signal_distance(binds.vectors, local.vectors)])
        support = 1 + int(self.support_fraction * n)
        best_local = _kth_smallest(d_local, support)
        best_any = best_local
        if context is not None and len(context):
            d_ctx = pairwise_signal_distance(binds.vectors, context.vectors, y_stats=context.stats)
            best_any = _kth_smallest(np.hstack([d_local, d_ctx]), support)
        no_info = ~np.isfinite(best_local)
        with np.errstate(invalid="ignore"):
            score = np.where(no_info, 0.0, best_local - best_any)
        if self.neighbour_support is not None:
            score = np.maximum(score, self._neighbour_ratio(d_own, binds, nbrs))
        accepted = score <= self.margin
        reason = "no-information" if no_info.all() else "contrast"
        return Decision(space, binds.ids, accepted, (~accepted).astype(int), 0, reason, score)

    def _neighbour_ratio(
        self, d_own: np.ndarray, binds: Binds, nbrs: Mapping[str, Binds]
    ) -> np.ndarray:
        """Per bind, its support in the space minus its best support in one neighbour
        (``s_S - min_m s_m`` of the module doc); -inf where the space or every neighbour
        holds too few binds."""
        n, q, floor = len(binds), self.neighbour_support or 0.0, self.neighbour_min_binds
        ratio = np.full(n, -np.inf)
        if n - 1 < floor:
            return ratio
        own = _kth_smallest(d_own, 1 + int(q * (n - 1)))
        best = np.full(n, np.inf)
        for nb in nbrs.values():
            if len(nb) >= floor:
                d = pairwise_signal_distance(binds.vectors, nb.vectors)
                best = np.minimum(best, _kth_smallest(d, 1 + int(q * len(nb))))
        fires = np.isfinite(best)
        if self.neighbour_outlier is not None:
            # only a bind the space itself supports worse than it supports its typical bind
            fires &= own - np.median(own) > self.neighbour_outlier
        with np.errstate(invalid="ignore"):
            return np.where(fires, own - best, -np.inf)


def _kth_smallest(d: np.ndarray, k: int) -> np.ndarray:
    """Per row, the k-th smallest entry (k clipped to the row length; inf if empty)."""
    if d.shape[1] == 0:
        return np.full(len(d), np.inf)
    k = min(k, d.shape[1])
    return np.partition(d, k - 1, axis=1)[:, k - 1]
