"""Who may do what: the admin token, seat tokens, the operator's login, Origin and Host.

Roles (docs/server.md, "Security and limits"):

- admin: ``Authorization: Bearer <admin token>``, or the operator's cookie set by
  ``POST /api/operator/login``. Creates and ends matches, claims seats, resets the
  stats, reads exports and demonstrations, annotates any trial. With no admin
  token configured (the loopback default) everyone is admin.
- seat holder: ``Authorization: Bearer <seat token>`` may annotate its own role's
  trials of that match (the teleop client's marks).

The cookie holds an HMAC of the admin token, not the token; it is ``HttpOnly``
and ``SameSite=Strict``, so another site's page cannot make the browser send it,
and state-changing requests with a foreign ``Origin`` are refused as well.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import logging
import math
import time
from typing import Annotated

from fastapi import APIRouter, HTTPException, Request, Response
from pydantic import Field
from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from arena_core.protocol import Body
from server.admission import Bucket, ReconnectGuard
from server.settings import ServerSettings
from server.tick_stats import ClientFaults

OPERATOR_COOKIE = "arena_operator"
OPERATOR_COOKIE_AGE_S = 7 * 24 * 3600
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
CHALLENGE = 'Bearer realm="arena"'


def _same(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode(), b.encode())


def unauthorized(message: str, error: str | None = None) -> HTTPException:
    challenge = CHALLENGE if error is None else f'{CHALLENGE}, error="{error}"'
    return HTTPException(401, message, headers={"WWW-Authenticate": challenge})


def bearer(request: Request) -> str | None:
    """The token of ``Authorization: Bearer <token>``; None without the header.

    Anything else in the header (no scheme, another scheme, spaces in the
    token) is a 401, not a silently accepted token.
    """
    value = request.headers.get("authorization")
    if value is None:
        return None
    scheme, _, token = value.partition(" ")
    token = token.strip(" ")
    if scheme.lower() != "bearer" or not token or " " in token:
        raise unauthorized(
            "malformed Authorization header: expected 'Bearer <token>'", "invalid_request"
        )
    return token


def operator_session(admin_token: str) -> str:
    """The cookie value for an operator logged in with ``admin_token``."""
    return hmac.new(admin_token.encode(), b"arena operator session", hashlib.sha256).hexdigest()


def settings_of(request: Request) -> ServerSettings:
    settings: ServerSettings = request.app.state.settings
    return settings


def is_admin(request: Request) -> bool:
    token = settings_of(request).admin_token
    if token is None:
        return True
    given = bearer(request)
    if given is not None and _same(given, token):
        return True
    cookie = request.cookies.get(OPERATOR_COOKIE)
    return cookie is not None and _same(cookie, operator_session(token))


async def require_admin(request: Request) -> None:
    """A dependency: ``async``, so no thread hop a request (see ``api.hub_of``)."""
    if not is_admin(request):
        raise unauthorized(
            "admin only: send 'Authorization: Bearer <admin token>' "
            "or log in as the operator at /operator.html"
        )


def holds_token(request: Request, seat_token: str | None) -> bool:
    """Whether the request carries ``seat_token`` as its Bearer token."""
    given = bearer(request)
    return given is not None and seat_token is not None and _same(given, seat_token)


# --- the operator's login ---------------------------------------------------------------

router = APIRouter(prefix="/api/operator", tags=["operator"])


class Login(Body):
    token: Annotated[str, Field(min_length=1, max_length=200)]


def _status(request: Request) -> dict[str, bool]:
    required = settings_of(request).admin_token is not None
    return {"required": required, "operator": is_admin(request)}


@router.get("")
def operator_status(request: Request) -> dict[str, bool]:
    """``required``: the server has an admin token; ``operator``: this client is admin."""
    return _status(request)


class LoginGuard:
    """Wrong tokens per client address: ``LOGIN_FAILURES`` a minute, then 429 (guessing)."""

    def __init__(self) -> None:
        self.failures: dict[str, Bucket] = {}

    def allowed(self, address: str) -> bool:
        bucket = self.failures.get(address)
        return bucket is None or bucket.peek(time.monotonic()) >= 1.0

    def failed(self, address: str) -> None:
        if len(self.failures) > 4096:
            self.failures.clear()
        now = time.monotonic()
        bucket = self.failures.setdefault(
            address, Bucket(LOGIN_FAILURES / 60.0, LOGIN_FAILURES, now)
        )
        bucket.take(1.0, now)


LOGIN_FAILURES = 10


@router.post("/login")
def login(body: Login, request: Request, response: Response) -> dict[str, bool]:
    token = settings_of(request).admin_token
    if token is None:
        return {"required": False, "operator": True}
    address = request.client.host if request.client is not None else "?"
    guard: LoginGuard = request.app.state.login_guard
    if not guard.allowed(address):
        raise HTTPException(429, "too many wrong tokens from this address: wait a minute")
    if not _same(body.token, token):
        guard.failed(address)
        raise unauthorized("wrong admin token")
    response.set_cookie(
        OPERATOR_COOKIE,
        operator_session(token),
        max_age=OPERATOR_COOKIE_AGE_S,
        path="/",
        httponly=True,
        samesite="strict",
    )
    return {"required": True, "operator": True}


@router.post("/logout")
def logout(request: Request, response: Response) -> dict[str, bool]:
    response.delete_cookie(OPERATOR_COOKIE, path="/", httponly=True, samesite="strict")
    return {"required": settings_of(request).admin_token is not None, "operator": False}


# --- Origin of state-changing requests ----------------------------------------------------


def origin_allowed(headers: Headers, allowed: tuple[str, ...]) -> bool:
    """No Origin (programs), the server's own origin (same Host), or a listed one."""
    origin = headers.get("origin")
    if origin is None or origin in allowed:
        return True
    scheme, sep, netloc = origin.partition("://")
    return bool(sep) and scheme in ("http", "https") and netloc == headers.get("host", "")


class OriginCheck:
    """Refuses (403) a POST/PATCH/PUT/DELETE whose browser ``Origin`` is not allowed."""

    def __init__(self, app: ASGIApp, allowed: tuple[str, ...]) -> None:
        self.app = app
        self.allowed = allowed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] not in SAFE_METHODS:
            headers = Headers(scope=scope)
            if not origin_allowed(headers, self.allowed):
                detail = f"origin not allowed: {headers.get('origin', '')[:100]}"
                await JSONResponse({"detail": detail}, status_code=403)(scope, receive, send)
                return
        await self.app(scope, receive, send)


# --- HTTP requests per address ------------------------------------------------------------

MAX_REFUSAL_DELAY_S = 1.0
BYTES_A_REQUEST = 64 * 1024  # a response counts one request more for each of these it sends
MAX_EXTRA_REQUESTS = 16.0  # ... at most this many more (a big export costs under a second)


class RequestRate:
    """HTTP requests per client address: ``rest_requests_per_s`` a second, bursts of
    ``rest_burst``; the addresses of ``reconnect_exempt`` (this machine) are never limited.

    A request past the budget is answered 429 with ``Retry-After``, and only after the
    wait (at most ``MAX_REFUSAL_DELAY_S``): a client that polls flat out, one request
    after the other, is paced to the budget instead of spinning on refusals, each of
    which costs the loop the matches tick on.

    A response counts one request more for each ``BYTES_A_REQUEST`` of body it sent (at
    most ``MAX_EXTRA_REQUESTS`` more): writing the bytes is most of what a big answer
    costs the loop (a 290 KB listing, ``limit=1000`` over 400 matches, is written on
    it), so a client reading it flat out gets about a fifth as many.
    """

    def __init__(self, app: ASGIApp, settings: ServerSettings, faults: ClientFaults) -> None:
        self.app = app
        self.faults = faults
        self.guard = ReconnectGuard(
            settings.rest_requests_per_s, settings.rest_burst, 0.0, 0.0, settings.reconnect_exempt
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        host = str(client[0]) if client else "?"
        guard = self.guard
        wait = guard.admit(host, time.monotonic())
        if wait <= 0:
            if host in guard.exempt or guard.rate <= 0:
                await self.app(scope, receive, send)
                return
            sent = 0

            async def counted(message: Message) -> None:
                nonlocal sent
                if message["type"] == "http.response.body":
                    sent += len(message.get("body", b""))
                await send(message)

            try:
                await self.app(scope, receive, counted)
            finally:
                extra = min(MAX_EXTRA_REQUESTS, sent // BYTES_A_REQUEST)
                guard.charge(host, extra, time.monotonic())
            return
        self.faults.report(host, "http_rate_limited", "429", logging.INFO)
        delay = min(wait, MAX_REFUSAL_DELAY_S)
        await asyncio.sleep(delay)
        retry = max(1, math.ceil(wait))
        detail = f"more than {self.guard.rate:g} requests a second from this address"
        response = JSONResponse(
            {"detail": detail}, status_code=429, headers={"Retry-After": str(retry)}
        )
        await response(scope, receive, send)
