"""Safe by default: an ASGI middleware in front of every route.

- Host check: on a loopback bind only ``127.0.0.1``, ``localhost`` and ``[::1]`` (with the
  port) are served, so a DNS-rebinding page cannot reach the vehicle.
- Access token (required on any other bind): the ``?token=`` of the URL printed at start sets
  an HttpOnly, SameSite=Strict cookie once (and is dropped from the address by a redirect);
  after that the cookie, or ``Authorization: Bearer TOKEN``, is required on every request.
- CSRF: every request but GET/HEAD needs an ``Origin`` (or ``Referer``) of this very host and
  the page's ``X-CSRF-Token`` (a per-server secret written into the page, which another site
  cannot read).
"""

from __future__ import annotations

import ipaddress
import secrets
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit

Scope = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[MutableMapping[str, Any]]]
Send = Callable[[MutableMapping[str, Any]], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

TOKEN_COOKIE = "spherepilot_token"
CSRF_HEADER = "x-csrf-token"
SAFE_METHODS = frozenset({"GET", "HEAD"})
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def is_loopback(host: str) -> bool:
    """True for a loopback address or ``localhost``."""
    if host.strip("[]") == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True, slots=True)
class AccessPolicy:
    """What the guard enforces: ``token`` (None: none needed), ``csrf_token``, and the Host
    headers served (None: any, for a token-protected bind)."""

    csrf_token: str
    token: str | None
    allowed_hosts: frozenset[str] | None

    @classmethod
    def for_bind(cls, host: str, port: int) -> AccessPolicy:
        """Loopback: host check, no token. Anywhere else: a fresh access token."""
        csrf = secrets.token_urlsafe(24)
        if is_loopback(host):
            names = {*LOOPBACK_NAMES, host if ":" not in host else f"[{host}]"}
            return cls(csrf, None, frozenset(f"{n}:{port}" for n in names))
        return cls(csrf, secrets.token_urlsafe(24), None)


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}


class AccessGuard:
    """The ASGI middleware enforcing an :class:`AccessPolicy` on HTTP requests."""

    def __init__(self, app: ASGIApp, policy: AccessPolicy) -> None:
        self.app, self.policy = app, policy

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        host = headers.get("host", "")
        allowed = self.policy.allowed_hosts
        if allowed is not None and host not in allowed:
            await _plain(send, 421, f"host {host!r} is not served here (use "
                                    f"{sorted(allowed)[0]})")
            return
        token = self.policy.token
        if token is not None:
            query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
            if secrets.compare_digest(query.get("token", ""), token):
                await _set_cookie_and_redirect(send, scope, query, token)
                return
            if not self._has_token(headers, token):
                await _plain(send, 401, "access token required: open the URL with ?token= "
                                        "printed by spherepilot-gcs web")
                return
        if scope["method"] not in SAFE_METHODS:
            why = self._csrf_refusal(headers, host)
            if why:
                await _plain(send, 403, why)
                return
        await self.app(scope, receive, send)

    @staticmethod
    def _has_token(headers: dict[str, str], token: str) -> bool:
        cookie = SimpleCookie()
        cookie.load(headers.get("cookie", ""))
        given = cookie[TOKEN_COOKIE].value if TOKEN_COOKIE in cookie else ""
        bearer = headers.get("authorization", "").removeprefix("Bearer ").strip()
        return any(secrets.compare_digest(v, token) for v in (given, bearer) if v)

    def _csrf_refusal(self, headers: dict[str, str], host: str) -> str:
        origin = headers.get("origin") or headers.get("referer") or ""
        parts = urlsplit(origin)
        if not origin or parts.netloc != host or parts.scheme not in ("http", "https"):
            return "cross-site request refused (Origin must be this page's)"
        if not secrets.compare_digest(headers.get(CSRF_HEADER, ""), self.policy.csrf_token):
            return "missing or wrong X-CSRF-Token (reload the page)"
        return ""


async def _plain(send: Send, status: int, text: str) -> None:
    body = (text + "\n").encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"text/plain; charset=utf-8"),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


async def _set_cookie_and_redirect(send: Send, scope: Scope, query: dict[str, str],
                                   token: str) -> None:
    rest = urlencode({k: v for k, v in query.items() if k != "token"})
    location = scope.get("path", "/") + (f"?{rest}" if rest else "")
    cookie = f"{TOKEN_COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
    await send({"type": "http.response.start", "status": 303,
                "headers": [(b"location", location.encode()), (b"set-cookie", cookie.encode()),
                            (b"content-length", b"0")]})
    await send({"type": "http.response.body", "body": b""})
