"""ASGI middleware of the service."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .problems import problem_response
from .security import NON_HTML_CSP, SECURITY_HEADERS

__all__ = ["BodySizeLimitMiddleware", "SecurityHeadersMiddleware", "add_security_headers"]

_BODYLESS_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


class BodySizeLimitMiddleware:
    """Refuse request bodies larger than ``max_body_bytes`` with 413, before anything parses them.

    A declared ``Content-Length`` over the limit is refused without reading a byte; a chunked
    (or lying) body is counted as it arrives and refused as soon as it passes the limit. Bodies
    within the limit are handed on unchanged. The connection is closed after a 413, since the
    rest of the body is never read.

    Parameters
    ----------
    app : ASGI application
    max_body_bytes : int
        Largest accepted body, in bytes.
    """

    def __init__(self, app: ASGIApp, max_body_bytes: int) -> None:
        self.app = app
        self.max_body_bytes = int(max_body_bytes)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in _BODYLESS_METHODS:
            await self.app(scope, receive, send)
            return
        declared = None
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await self._refuse(scope, receive, send, 400, "Content-Length is not a "
                                       "number.")
                    return
        if declared is not None and declared > self.max_body_bytes:
            await self._too_large(scope, receive, send)
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                await self._too_large(scope, receive, send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _too_large(self, scope: Scope, receive: Receive, send: Send) -> None:
        await self._refuse(scope, receive, send, 413,
                           f"The request body is larger than this server's limit of "
                           f"{self.max_body_bytes} bytes.", slug="body-too-large",
                           title="Content too large", max_body_bytes=self.max_body_bytes)

    @staticmethod
    async def _refuse(scope: Scope, receive: Receive, send: Send, status: int, detail: str,
                      slug: str | None = None, **extra: object) -> None:
        response = problem_response(status, slug, detail, instance=scope.get("path"),
                                    headers={"Connection": "close"}, **extra)
        await response(scope, receive, send)


_CSP = b"content-security-policy"


def add_security_headers(headers: list[tuple[bytes, bytes]]) -> list[tuple[bytes, bytes]]:
    """``headers`` (raw ASGI pairs) with :data:`~service.security.SECURITY_HEADERS` added.

    A header the response sets itself is left as it is. A response that is not an HTML page
    and has no Content-Security-Policy gets one that allows nothing (the page routes set
    their own policy).
    """
    present = {name.lower() for name, _ in headers}
    extra = [(name.lower().encode("latin-1"), value.encode("latin-1"))
             for name, value in SECURITY_HEADERS if name.lower().encode("latin-1") not in present]
    if _CSP not in present:
        content_type = next((value for name, value in headers
                             if name.lower() == b"content-type"), b"")
        if not content_type.lower().startswith(b"text/html"):
            extra.append((_CSP, NON_HTML_CSP.encode("latin-1")))
    return headers + extra if extra else headers


class SecurityHeadersMiddleware:
    """Add the security headers to every HTTP response (see :func:`add_security_headers`).

    Parameters
    ----------
    app : ASGI application
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message,
                           "headers": add_security_headers(list(message.get("headers", [])))}
            await send(message)

        await self.app(scope, receive, send_with_headers)
