"""One examination: the filter over a space's newest binds, statuses written.

:func:`examine_space` runs :class:`oil.organic.bind_filter.BindFilter` (Algorithm 2, or
the contrast method) over the newest ``max_space_binds`` binds of a space against its
neighbours' accepted binds, and stores every changed status, cluster and reason.

An administrator's override (``binds.override``) outranks the decision: an overridden
bind takes part in the clustering like any other, but its status is the override's
(its details keep the filter's reason and verdict, ``filter_status``); the filter never
changes it, on a new bind or a reclassify.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from oil.organic.bind_filter import Decision
from server.models import SpaceRow
from server.organic.config import OrganicConfig
from server.organic.inputs import FilterInputs
from server.organic.statuses import StatusChange, StatusWrites, store_statuses
from server.organic.vectors import OwnBind, accepted_before


@dataclass
class Examined:
    space_id: int
    changed: bool  #: the accepted set differs from before (a new bind counts as not accepted)
    bound_before: bool
    bound_after: bool
    decision: Decision | None = None
    flipped: bool = False  #: an earlier bind changed status, or the space became bound


_FORCED = {"accept": "accepted", "reject": "rejected"}


def forced_status(override: str | None, verdict: str) -> str:
    """The status a bind gets: its ``override``'s, else the filter's ``verdict``."""
    return _FORCED.get(override or "", verdict)


@dataclass(frozen=True)
class _Window:
    """The space's binds under decision; older ones keep their status but still make the
    space bound (asked only when the window alone would call it unbound)."""

    own: list[OwnBind]
    full: bool
    oldest: int

    def older(self, session: Session, space_id: int) -> bool:
        return self.full and accepted_before(session, space_id, self.oldest)


def _window(
    session: Session,
    inputs: FilterInputs,
    space_id: int,
    window: int,
    new_bind_id: int | None,
) -> _Window:
    own = inputs.own_binds(session, space_id, window, new_bind_id)
    full, oldest = len(own) >= window, min((b.id for b in own), default=0)
    if new_bind_id is not None and all(b.id != new_bind_id for b in own):
        # A window's worth of binds committed after ours was inserted (rare): it is
        # decided all the same.
        own.append(inputs.new_bind(session, new_bind_id))
    return _Window(own, full, oldest)


def _accept_all(
    session: Session,
    writes: StatusWrites,
    space_id: int,
    win: _Window,
    before: set[int],
    new_bind_id: int | None,
) -> Examined:
    """The filter switched off: every bind accepted (fingerprints from all binds)."""
    reason = {"reason": "filter-disabled"}
    changes = [
        StatusChange(
            b.id, forced_status(b.override, "accepted"), 0, _details(b, "accepted", reason)
        )
        for b in win.own
        if b.status != forced_status(b.override, "accepted") or b.id == new_bind_id
    ]
    store_statuses(session, writes, changes, space_id)
    after = {b.id for b in win.own if forced_status(b.override, "accepted") == "accepted"}
    bound = bool(before) or win.older(session, space_id)
    bound_after = bool(after) or win.older(session, space_id)
    return Examined(space_id, after != before, bound, bound_after, None, bound_after and not bound)


def _details(b: OwnBind, verdict: str, details: dict[str, Any]) -> dict[str, Any]:
    """The details of a decision; an overridden bind's also name the override and what
    the filter said."""
    if b.override:
        return {**details, "override": b.override, "filter_status": verdict}
    return details


def _changes(
    own: list[OwnBind],
    decision: Decision,
    config: OrganicConfig,
    n_neighbours: int,
    new_bind_id: int | None,
) -> tuple[list[StatusChange], set[int]]:
    """The status rows to write and the accepted set after the decision. The details of
    the decision that set a bind's current status are rewritten only then (no write per
    bind of the space on every new bind)."""
    scores = decision.scores
    changes: list[StatusChange] = []
    after: set[int] = set()
    for i, b in enumerate(own):
        verdict = "accepted" if bool(decision.accepted[i]) else "rejected"
        status = forced_status(b.override, verdict)
        cluster = int(decision.labels[i])
        if status == "accepted":
            after.add(b.id)
        if b.status == status and b.cluster == cluster and b.id != new_bind_id:
            continue
        details: dict[str, Any] = {
            "reason": decision.reason,
            "method": config.method,
            "chosen": decision.chosen,
            "neighbours_with_accepted_binds": n_neighbours,
        }
        if config.method == "contrast" and len(scores) == len(own):
            details["score"] = round(float(scores[i]), 3)
        elif decision.reason == "eq3.4" and len(scores):
            details["cluster_scores"] = [round(float(x), 3) for x in scores]
        changes.append(StatusChange(b.id, status, cluster, _details(b, verdict, details)))
    return changes, after


def examine_space(
    session: Session,
    *,
    space: SpaceRow,
    config: OrganicConfig,
    inputs: FilterInputs,
    writes: StatusWrites,
    nbr_ids: list[int],
    new_bind_id: int | None = None,
    defer_new: bool = False,
) -> Examined:
    """Run the filter over the newest ``config.max_space_binds`` binds of ``space`` (the
    new bind among them), store statuses and clusters; older binds keep theirs.

    ``inputs`` says where the binds come from (SQL, or a validated cache whose lock the
    caller holds); ``writes`` logs the status writes. ``defer_new``: if only the new
    bind's row changes, hold its write back (:mod:`server.organic.statuses`)."""
    win = _window(session, inputs, space.id, config.max_space_binds, new_bind_id)
    own = win.own
    before = {b.id for b in own if b.status == "accepted" and b.id != new_bind_id}
    if not own:
        return Examined(space.id, False, False, False)
    if not config.enabled:
        return _accept_all(session, writes, space.id, win, before, new_bind_id)
    binds, nbr, context = inputs.groups(
        session, space=space, own=own, nbr_ids=nbr_ids, config=config, writes=writes
    )
    decision = config.bind_filter().examine(str(space.id), binds, nbr, context)
    changes, after = _changes(own, decision, config, len(nbr), new_bind_id)
    defer = defer_new and all(ch.id == new_bind_id for ch in changes)
    store_statuses(session, writes, changes, space.id, defer=defer)
    old = after - {new_bind_id} if new_bind_id is not None else after
    bound_before = bool(before) or win.older(session, space.id)
    bound_after = bool(after) or (bound_before if not before else win.older(session, space.id))
    flipped = old != before or (not bound_before and bool(after))
    return Examined(space.id, after != before, bound_before, bound_after, decision, flipped)
