"""ASGI middleware of the service."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .problems import problem_response

__all__ = ["BodySizeLimitMiddleware"]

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
