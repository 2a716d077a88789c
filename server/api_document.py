"""The OpenAPI document says every answer the server gives, and ``OPTIONS`` agrees with it.

FastAPI documents a route's own answers (its 200, and 422 for its parameters and
body); the routes of ``server/api.py`` declare their own refusals (404, 409,
429, ...) with ``responses=``. What every route can answer because of the layers
in front of it is added here, at the first request for the document (so the
routers included after this one are covered too), from the same facts those
layers act on:

- 400: a ``Host`` the server does not answer to (Starlette's TrustedHostMiddleware,
  ``text/plain``); a body that cannot be read as JSON (FastAPI, ``{"detail"}``);
- 401: routes behind ``access.require_admin`` (with ``WWW-Authenticate``);
- 403 and 413: ``POST``/``PATCH``/``PUT``/``DELETE`` from a browser ``Origin`` that is
  not allowed (``access.OriginCheck``), and a body above 256 KiB (``admission.BodyLimit``);
- 404: a route whose path names a match or a study session (``{match_id}``,
  ``{session_id}``) that does not exist: the convention of every router here;
- 408: a body that arrives too slowly (``server/transport.py``);
- 422: besides FastAPI's list of bad fields, ``{"detail": "<what is wrong>"}`` of a
  route that checks more than the schema says (an agent seat without an agent name);
- 429: more requests a second from one address than ``rest_requests_per_s``
  (``access.RequestRate``, with ``Retry-After``; this machine is exempt).

``MethodsOfPath``: a method that a path of the API does not have, ``OPTIONS``
included, is answered 405 with an ``Allow`` naming exactly the path's methods.
Starlette's router named the methods of the path's first route only (FastAPI
makes one route per method), or the static files' ``GET, HEAD`` when they are
mounted at ``/``. The server answers no CORS preflight: a cross-origin write is
refused anyway (403).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable, Iterator
from typing import Any

from fastapi import FastAPI, routing
from fastapi.routing import RouteContext
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from server import access
from server.access import SAFE_METHODS, require_admin

API_PREFIX = "/api/"
_DETAIL = {
    "type": "object",
    "properties": {"detail": {"type": "string"}},
    "required": ["detail"],
}
_JSON = {"application/json": {"schema": _DETAIL}}
_CHALLENGE = {
    "WWW-Authenticate": {
        "description": 'Bearer realm="arena"',
        "schema": {"type": "string"},
    }
}

BAD_HOST = {
    "description": "a Host the server does not answer to (arena serve --allow-host)",
    "content": {"text/plain": {"schema": {"type": "string"}}},
}
UNREADABLE_BODY = {"description": "the body is not JSON", "content": _JSON}
ADMIN_ONLY = {
    "description": "admin only: 'Authorization: Bearer <admin token>' or the operator's cookie",
    "content": _JSON,
    "headers": _CHALLENGE,
}
FOREIGN_ORIGIN = {"description": "a browser Origin that is not the server's", "content": _JSON}
SLOW_BODY = {"description": "the body came too slowly", "content": _JSON}
BIG_BODY = {"description": "a body above 256 KiB", "content": _JSON}
NAMED = {"description": "no such match or study session", "content": _JSON}
RATE = {
    "description": "too many requests a second from this address",
    "content": _JSON,
    "headers": {"Retry-After": {"description": "seconds", "schema": {"type": "integer"}}},
}
NAMING_PARAMETERS = ("{match_id}", "{session_id}")
# server/access.py's own routes: a malformed Authorization header (with an admin token
# set), a wrong token, too many wrong tokens from one address
MALFORMED = {
    "description": "a malformed Authorization header",
    "content": _JSON,
    "headers": _CHALLENGE,
}
ROUTE_ANSWERS: dict[Callable[..., Any], dict[int, dict[str, Any]]] = {
    access.operator_status: {401: MALFORMED},
    access.login: {
        401: {"description": "a wrong admin token", "content": _JSON, "headers": _CHALLENGE},
        429: {"description": "too many wrong tokens from this address", "content": _JSON},
    },
}


def _admin_only(route: RouteContext) -> bool:
    stack = list(route.dependant.dependencies)
    while stack:
        dep = stack.pop()
        if dep.call is require_admin:
            return True
        stack.extend(dep.dependencies)
    return False


def api_routes(app: FastAPI) -> Iterator[RouteContext]:
    """The routes of the API in the document (those of every included router)."""
    for route in routing.iter_route_contexts(app.routes):
        path = route.path_format or ""
        if (
            route.methods
            and getattr(route, "include_in_schema", False)
            and path.startswith(API_PREFIX)
        ):
            yield route


def _add(responses: dict[str, Any], status: int, answer: dict[str, Any]) -> None:
    """``answer`` for ``status``, merged into what the route declares (its content types kept)."""
    have = responses.get(str(status))
    if have is None:
        responses[str(status)] = copy.deepcopy(answer)
        return
    content = have.setdefault("content", {})
    for media, body in answer.get("content", {}).items():
        content.setdefault(media, copy.deepcopy(body))
    if "headers" in answer:
        have.setdefault("headers", {}).update(copy.deepcopy(answer["headers"]))
    if answer["description"] not in have.get("description", ""):
        have["description"] = f"{have.get('description', '')}; or {answer['description']}"


def _either_422(answer: dict[str, Any]) -> None:
    body = answer.setdefault("content", {}).setdefault("application/json", {})
    schema = body.get("schema")
    if schema is None:
        body["schema"] = _DETAIL
    elif _DETAIL not in schema.get("anyOf", ()):
        body["schema"] = {"anyOf": [schema, _DETAIL]}
    if "in words" not in answer.get("description", ""):
        answer["description"] = f"{answer.get('description', '')}; or what is wrong, in words"


def declare_layer_answers(app: FastAPI, document: dict[str, Any]) -> None:
    """Adds the answers of the layers in front of the routes to each operation of ``document``."""
    for route in api_routes(app):
        for method in route.methods or ():
            op = document["paths"].get(route.path_format, {}).get(method.lower())
            if op is None:
                continue
            responses = op.setdefault("responses", {})
            own = ROUTE_ANSWERS.get(route.endpoint, {}) if route.endpoint is not None else {}
            for status, answer in own.items():
                _add(responses, status, answer)
            _add(responses, 400, BAD_HOST)
            _add(responses, 429, RATE)
            if any(p in (route.path_format or "") for p in NAMING_PARAMETERS):
                _add(responses, 404, NAMED)
            if "422" in responses:
                _either_422(responses["422"])
            if _admin_only(route):
                _add(responses, 401, ADMIN_ONLY)
            if method not in SAFE_METHODS:
                _add(responses, 403, FOREIGN_ORIGIN)
                _add(responses, 408, SLOW_BODY)
                _add(responses, 413, BIG_BODY)
                if getattr(route, "body_field", None) is not None:
                    _add(responses, 400, UNREADABLE_BODY)


def _document(app: FastAPI) -> Callable[[], dict[str, Any]]:
    fastapis = app.openapi
    done: list[int] = []  # the id of the document FastAPI cached, once declared

    def openapi() -> dict[str, Any]:
        document = fastapis()
        if done != [id(document)]:
            declare_layer_answers(app, document)
            done[:] = [id(document)]
        return document

    return openapi


class MethodsOfPath:
    """405 with the path's own ``Allow`` for a method that an ``/api/`` path does not have."""

    def __init__(self, app: ASGIApp, api: FastAPI) -> None:
        self.app = app
        self.api = api
        self.paths: list[tuple[re.Pattern[str], set[str]]] | None = None

    def methods(self, path: str) -> set[str]:
        if self.paths is None:  # every router is included once the server serves
            self.paths = [(r.path_regex, set(r.methods or ())) for r in api_routes(self.api)]
        out: set[str] = set()
        for regex, methods in self.paths:
            if regex.match(path):
                out |= methods
        return out

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"].startswith(API_PREFIX):
            methods = self.methods(scope["path"])
            if methods and scope["method"] not in methods:
                allow = ", ".join(sorted(methods))
                answer = JSONResponse(
                    {"detail": "Method Not Allowed"}, status_code=405, headers={"Allow": allow}
                )
                await answer(scope, receive, send)
                return
        await self.app(scope, receive, send)


def install(app: FastAPI) -> None:
    """The layer answers in the document, and ``MethodsOfPath`` (call before the other layers)."""
    app.openapi = _document(app)  # type: ignore[method-assign]
    app.add_middleware(MethodsOfPath, api=app)
