"""The web front end: ``/`` is the page, ``/static/<file>`` its ES modules, style sheet and icon.

Nothing is built: the files in ``service/static`` are served as they are. Every response
carries a strict Content-Security-Policy (scripts, styles and workers only from this origin,
no inline code, no framing) and the usual hardening headers.

The page talks to the API of the origin that served it. ``/?api=https://other.example`` points
it at another FroD service instead (which must allow this origin through its
``FROD_CORS_ORIGINS``); that one origin is then added to the page's ``connect-src``. The
page keeps API keys per API origin, so such a link never sends the key of one service to
another.
"""

from __future__ import annotations

import hashlib
import re
from functools import lru_cache
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Header, Query, Response

from ..problems import Problem

__all__ = ["STATIC_DIR", "content_security_policy", "router"]

router = APIRouter(include_in_schema=False)

#: Folder of the page's files.
STATIC_DIR = Path(__file__).resolve().parents[1] / "static"

_MEDIA_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
}
#: Static file names: flat, no dots but the extension's, so no path reaches outside the folder.
_STATIC_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}\.(?:html|js|css|svg)")
#: An origin the page may be pointed at: scheme, host (name, IPv4 or bracketed IPv6), port.
_ORIGIN = re.compile(r"https?://(?:[A-Za-z0-9-]+(?:\.[A-Za-z0-9-]+)*|\[[0-9A-Fa-f:.]+\])"
                     r"(?::[0-9]{1,5})?")

_HARDENING = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
    "Cross-Origin-Opener-Policy": "same-origin",
    "Cross-Origin-Resource-Policy": "same-origin",
    "Permissions-Policy": "camera=(), microphone=(), geolocation=(), payment=(), usb=()",
}


def content_security_policy(api_origin: str | None = None) -> str:
    """The page's Content-Security-Policy.

    Parameters
    ----------
    api_origin : str, optional
        Another origin the page may call (already validated), besides its own.

    Returns
    -------
    str
        The header value: everything from this origin only, no inline scripts or styles,
        ``blob:`` images (previews fetched with an API key), no framing, no plugins.
    """
    connect = "'self'" + (f" {api_origin}" if api_origin else "")
    return "; ".join([
        "default-src 'none'",
        "script-src 'self'",
        "style-src 'self'",
        "img-src 'self' blob:",
        "font-src 'self'",
        f"connect-src {connect}",
        "worker-src 'self'",
        "manifest-src 'self'",
        "base-uri 'none'",
        "form-action 'none'",
        "frame-ancestors 'none'",
    ])


@lru_cache(maxsize=64)
def _read(path: Path, mtime_ns: int) -> tuple[bytes, str]:
    # Keyed by modification time, so an edited file is served fresh without a restart.
    data = path.read_bytes()
    return data, f'"{hashlib.sha256(data).hexdigest()[:32]}"'


def _serve(name: str, if_none_match: str | None, api_origin: str | None = None) -> Response:
    path = STATIC_DIR / name
    if not _STATIC_NAME.fullmatch(name) or not path.is_file():
        raise Problem(404, None, f"There is no resource at /static/{name}.")
    data, etag = _read(path, path.stat().st_mtime_ns)
    headers = {**_HARDENING, "Content-Security-Policy": content_security_policy(api_origin)}
    if api_origin:
        # The policy depends on the query: no cache may hand it out for another one.
        headers["Cache-Control"] = "no-store"
        return Response(data, media_type=_MEDIA_TYPES[path.suffix], headers=headers)
    # Revalidate every time: the files change with the service, and the ETag is cheap.
    headers.update({"Cache-Control": "no-cache", "ETag": etag})
    if if_none_match and etag in [tag.strip().removeprefix("W/")
                                  for tag in if_none_match.split(",")]:
        return Response(status_code=304, headers=headers)
    return Response(data, media_type=_MEDIA_TYPES[path.suffix], headers=headers)


@router.api_route("/", methods=["GET", "HEAD"], summary="The web front end")
def index(
    api: Annotated[str | None, Query(max_length=300)] = None,
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """The page; ``?api=<origin>`` points it at another service's API."""
    api_origin = api.rstrip("/") if api and _ORIGIN.fullmatch(api.rstrip("/")) else None
    return _serve("index.html", if_none_match, api_origin)


@router.api_route("/static/{name}", methods=["GET", "HEAD"], summary="A file of the page")
def static_file(name: str,
                if_none_match: Annotated[str | None, Header()] = None) -> Response:
    """A module, style sheet or icon of the page."""
    return _serve(name, if_none_match)
