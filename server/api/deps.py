"""Request dependencies as ``Annotated`` aliases: session, settings, current user."""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

from fastapi import Depends, Path, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from oil.floorplan.limits import MAX_NAME_LENGTH
from server.auth import TokenCheck, check_token, touch_token
from server.models import Role, UserRow
from server.organic.pipeline import BindPipeline
from server.problems import Problem, expired_token_problem
from server.settings import Settings

bearer = HTTPBearer(auto_error=False, description="an OIL API token (`oil admin create-token`)")


async def get_settings_dep(request: Request) -> Settings:
    # ``async``: no I/O, so no worker-thread hop (FastAPI runs a sync dependency in one).
    return request.app.state.settings


def _request_session(maker: sessionmaker[Session]) -> Iterator[Session]:
    """A request's session, closed after it, except when the request was cancelled (the
    server shutting down): its worker thread may still be using the session, and closing
    it from here raised ``IllegalStateChangeError`` (a 500 instead of the shutdown's 503).
    The thread's own work ends with it, or with the process."""
    session = maker()
    cancelled = False
    try:
        yield session
    except asyncio.CancelledError:
        cancelled = True
        raise
    finally:
        if not cancelled:
            session.close()


def get_session(request: Request) -> Iterator[Session]:
    yield from _request_session(request.app.state.sessionmaker)


def get_read_session(request: Request) -> Iterator[Session]:
    """A session for read-only endpoints (on SQLite: deferred, never waits for a writer)."""
    yield from _request_session(request.app.state.read_sessionmaker)


async def get_pipeline(request: Request) -> BindPipeline | None:
    """The app's bind pipeline (None: derived state switched off)."""
    return request.app.state.pipeline


def pipeline_of(request: Request) -> BindPipeline | None:
    return request.app.state.pipeline


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
PipelineDep = Annotated[BindPipeline | None, Depends(get_pipeline)]
SessionDep = Annotated[Session, Depends(get_session)]
ReadSessionDep = Annotated[Session, Depends(get_read_session)]
Credentials = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]

_CHALLENGE = {"WWW-Authenticate": 'Bearer realm="oil"'}
log = logging.getLogger("oil.server")


def _refusal(check: TokenCheck) -> Problem:
    """The 401 of a refused token: ``token-expired`` for an expired one, one answer for an
    unknown or revoked one (which of the two is not told)."""
    if check.status == "expired":
        return expired_token_problem()
    return Problem(
        401, "invalid or revoked token", field="header.Authorization", headers=_CHALLENGE
    )


def _token_check(
    request: Request, session: Session, credentials: HTTPAuthorizationCredentials | None
) -> TokenCheck:
    """The lookup of the request's bearer token in ``session`` (401 if missing, unknown,
    revoked or expired)."""
    if credentials is None or not credentials.credentials:
        raise Problem(401, "missing bearer token", field="header.Authorization", headers=_CHALLENGE)
    touch = request.app.state.settings.token_touch_seconds
    check = check_token(session, credentials.credentials, touch_seconds=touch)
    if check.status != "ok":
        raise _refusal(check)
    return check


#: One background record of a token's use at a time per process, held by its thread from
#: the request that starts it until the record is done: while one waits (e.g. for
#: SQLite's writer lock behind a long write), others are skipped rather than piling up
#: threads; a skipped token is still due, so a later request records it.
_touching = threading.Lock()


def _touch(maker: sessionmaker[Session], check: TokenCheck, touch: float) -> None:
    """Record a token's use in a short write transaction of its own: best effort, never a
    failed request; what is logged names the token's row, never its secret. Releases
    :data:`_touching`."""
    try:
        with maker() as session:
            touch_token(session, check, touch_seconds=touch)
            session.commit()
    except SQLAlchemyError as exc:
        log.warning("token %s: last use not recorded: %s", check.token_pk, type(exc).__name__)
    finally:
        _touching.release()


def _touch_in_background(request: Request, check: TokenCheck) -> None:
    """:func:`_touch` in a thread of its own, so the request never waits for it — not
    even for a writer lock its own write session holds until it ends (a FastAPI
    background task would run before that session is closed, and wait for it)."""
    if not _touching.acquire(blocking=False):
        return
    args = (request.app.state.sessionmaker, check, request.app.state.settings.token_touch_seconds)
    try:
        threading.Thread(target=_touch, args=args, name="oil-token-touch", daemon=True).start()
    except RuntimeError:  # no thread to be had (interpreter shutting down): not recorded
        _touching.release()


def wait_for_touches() -> None:
    """Block until no background record of a token's use is in flight (tests, tools)."""
    with _touching:
        pass


def _read_check(request: Request, credentials: HTTPAuthorizationCredentials | None) -> TokenCheck:
    """:func:`_token_check` in a short read-only session of its own (no write lock on
    SQLite); the user is returned detached, with its columns loaded."""
    with request.app.state.read_sessionmaker() as session:
        check = _token_check(request, session, credentials)
        assert check.user is not None
        session.expunge(check.user)
    return check


def current_user(request: Request, credentials: Credentials) -> UserRow:
    """The user of the request's bearer token (401 if missing, unknown, revoked or
    expired).

    Looked up in a short read-only session of its own (no write lock on SQLite); the user
    is returned detached, with its columns loaded. When the token's last use is due to be
    recorded (once per ``OIL_TOKEN_TOUCH_SECONDS``), that write runs in a thread of its own.
    """
    check = _read_check(request, credentials)
    if check.touch_due:
        _touch_in_background(request, check)
    assert check.user is not None
    return check.user


def writer_user_in(
    session: Session, request: Request, credentials: HTTPAuthorizationCredentials | None
) -> UserRow:
    """:func:`current_user` for the hot write endpoints, given the request's write session:
    on PostgreSQL looked up in that session — one connection and transaction per request
    instead of two (no second pool ping, no second rollback); on SQLite in the read
    session as before, since a write session's first statement takes the writer lock,
    which would then be held through the rest of the request's set-up (measured: fewer
    binds/s). A due record of the token's use is part of the request's transaction
    (committed with it, once per ``OIL_TOKEN_TOUCH_SECONDS``)."""
    if session.get_bind().dialect.name == "sqlite":
        check = _read_check(request, credentials)
    else:
        try:
            check = _token_check(request, session, credentials)
        except Problem:
            session.rollback()
            raise
    if check.touch_due:
        touch_token(session, check, touch_seconds=request.app.state.settings.token_touch_seconds)
    assert check.user is not None
    return check.user


async def bearer_credentials(credentials: Credentials) -> HTTPAuthorizationCredentials:
    """The request's bearer credentials; 401 at once when there are none (no I/O, so it
    runs before the body is read: a request without a token learns nothing about its
    body). A present token is looked up later, in the request's worker-thread hop."""
    if credentials is None or not credentials.credentials:
        raise Problem(401, "missing bearer token", field="header.Authorization", headers=_CHALLENGE)
    return credentials


BearerCredentials = Annotated[HTTPAuthorizationCredentials, Depends(bearer_credentials)]


@contextmanager
def writer_session(
    request: Request, credentials: HTTPAuthorizationCredentials | None
) -> Iterator[tuple[Session, UserRow]]:
    """A write session and the request's user, for a hot write endpoint that runs its
    whole request in one worker-thread hop (``run_in_threadpool``) instead of one hop per
    sync dependency."""
    with request.app.state.sessionmaker() as session:
        yield session, writer_user_in(session, request, credentials)


def admin_user(user: Annotated[UserRow, Depends(current_user)]) -> UserRow:
    """The current user, who must be an admin (403 otherwise)."""
    if user.role != Role.ADMIN.value:
        raise Problem(403, "this endpoint needs an admin token", field="header.Authorization")
    return user


CurrentUser = Annotated[UserRow, Depends(current_user)]
AdminUser = Annotated[UserRow, Depends(admin_user)]


async def require_json(request: Request) -> None:  # (no I/O: no thread hop)
    """415 unless the request body is declared JSON (``application/json`` or ``+json``)."""
    raw = request.headers.get("content-type", "")
    mt = raw.split(";", 1)[0].strip().lower()
    if not (mt == "application/json" or (mt.startswith("application/") and mt.endswith("+json"))):
        raise Problem(
            415,
            f"unsupported media type {mt or '(none)'!r}; send application/json",
            field="header.Content-Type",
        )


JsonBody = Depends(require_json)


#: Path parameters naming a building or a floor (the limits of oil.floorplan.limits).
BuildingPath = Annotated[
    str,
    Path(
        min_length=1,
        max_length=MAX_NAME_LENGTH,
        description="the building's name",
        examples=["32"],
    ),
]
FloorPath = Annotated[
    str,
    Path(min_length=1, max_length=MAX_NAME_LENGTH, description="the floor's name", examples=["1"]),
]
