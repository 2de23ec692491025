"""Orchestration: what happens, in order, when a bind or a floor plan comes in.

A bind: store it (:func:`server.services.binds.store_bind`, no commit) → run the bind
pipeline on it (:meth:`server.organic.pipeline.BindPipeline.on_bind_stored`) → commit →
tell the pipeline it committed (or, on any error, roll back and tell it that). A plan:
check it → build its route network (no transaction yet: seconds for a large plan, not
under the database's locks) → store the plan → store the network → the pipeline after the
import → commit. Without a pipeline (``derived_state`` off) only the storing steps run.

Everything one step hands to the next is an explicit value: the
:class:`~server.organic.pipeline.BindTransaction` of a bind, the
:class:`~server.services.routes.BuiltNetwork` of a plan.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from oil.floorplan.io import detect_format
from oil.floorplan.model import Building
from oil.floorplan.validation import ImportResult
from server.models import UserRow
from server.organic.derived import Outcome
from server.organic.pipeline import BindPipeline, BindTransaction
from server.services import bind_review, binds, buildings, floorplans, routes
from server.services.binds import BindOutcome, BindRequest
from server.services.buildings import ImportOutcome


def ingest_bind(
    session: Session,
    *,
    pipeline: BindPipeline | None,
    user: UserRow,
    request: BindRequest,
    max_seconds: float,
) -> BindOutcome:
    """Store a bind, run the pipeline on it and commit (idempotent on its UUID)."""
    tx: BindTransaction | None = None
    try:
        outcome = binds.store_bind(session, user=user, request=request, max_seconds=max_seconds)
        if not outcome.created:
            return outcome
        if pipeline is not None:
            tx = BindTransaction(outcome.bind, readings=outcome.readings)
            pipeline.on_bind_stored(session, tx)
        session.commit()
    except IntegrityError:
        # Lost a race with an identical request: the unique constraint on client_uuid
        # fired. Nothing of ours is kept; answer with the winner's bind.
        _rolled_back(session, pipeline, tx)
        existing = binds.find_bind(session, client_uuid=request.client_uuid)
        if existing is None:
            raise
        return binds.replay(existing, user=user, request=request)
    except BaseException:
        _rolled_back(session, pipeline, tx)
        raise
    if pipeline is not None and tx is not None:
        pipeline.committed(tx)
    return outcome


def _rolled_back(
    session: Session, pipeline: BindPipeline | None, tx: BindTransaction | None
) -> None:
    session.rollback()
    if pipeline is not None and tx is not None:
        pipeline.rolled_back(tx)


def import_building(
    session: Session,
    *,
    pipeline: BindPipeline | None,
    name: str,
    building: Building,
    source_format: str | None = None,
) -> ImportOutcome:
    """Replace building ``name``'s plan with ``building``, with its route network and
    derived state, in one transaction (commits)."""
    buildings.check_plan(building)
    built = routes.build(building) if pipeline is not None else None  # no transaction yet
    for attempt in (1, 2):
        try:
            outcome = buildings.store_plan(
                session, name=name, building=building, source_format=source_format
            )
            if built is not None:
                routes.store(session, row=outcome.building, built=built)
            if pipeline is not None:
                pipeline.after_import(session, outcome.building)
            session.commit()
            return outcome
        except IntegrityError:
            # Two first imports of one building raced on its unique name: the loser rolls
            # back and retries once, now finding (and locking) the winner's row.
            session.rollback()
            if attempt == 2:
                raise
        except BaseException:
            session.rollback()
            raise
    raise AssertionError("unreachable")  # pragma: no cover


def store_floorplan(
    session: Session,
    *,
    pipeline: BindPipeline | None,
    name: str,
    result: ImportResult,
    format: str | None,
) -> dict[str, Any]:
    """Store a parsed plan as building ``name``; the import report as a JSON-ready dict."""
    source_format = floorplans.source_format(result, format)
    outcome = import_building(
        session, pipeline=pipeline, name=name, building=result.building, source_format=source_format
    )
    return floorplans.import_report(name, result, outcome, source_format)


def import_floorplan(
    session: Session,
    *,
    pipeline: BindPipeline | None,
    name: str,
    data: bytes,
    format: str = "auto",
    units: str | float = "m",
    type_overrides: Mapping[str, str] | None = None,
    dry_run: bool = False,
) -> dict[str, Any]:
    """Parse ``data`` and store it as building ``name`` (see :func:`store_floorplan`);
    ``dry_run``: check it the same way and report what the import would do, storing
    nothing (:func:`server.services.floorplans.dry_run_report`)."""
    result = floorplans.parse_floorplan(
        data, format=format, units=units, building_name=name, type_overrides=type_overrides
    )
    if format == "auto":
        format = detect_format(data)  # parsed already, so it is one of the formats
    if dry_run:
        buildings.check_plan(result.building)
        try:
            return floorplans.dry_run_report(
                session,
                name=name,
                result=result,
                source_format=floorplans.source_format(result, format),
            )
        finally:
            session.rollback()  # (read only: nothing to keep)
    return store_floorplan(session, pipeline=pipeline, name=name, result=result, format=format)


def override_bind(
    session: Session, *, pipeline: BindPipeline, client_uuid: uuid.UUID, override: str
) -> tuple[dict[str, Any], Outcome]:
    """An administrator's override of a bind (``accept``/``reject``/``auto``), its space's
    fingerprint and coverage rebuilt, and commit; the bind's review row and the outcome."""
    try:
        bind = bind_review.find_bind(session, client_uuid=client_uuid)
        outcome = pipeline.set_override(
            session, bind=bind, override=None if override == "auto" else override
        )
        (row,) = bind_review.bind_rows(session, [bind.id])
        session.commit()
    except BaseException:
        session.rollback()
        raise
    pipeline.remember(outcome)
    return row, outcome
