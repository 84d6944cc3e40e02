"""``/v1/examples``: the example geometries, ready to submit to ``POST /v1/mesh-jobs``.

The examples are the project's shared test geometries. They are read from, in order:
``FROD_EXAMPLES_DIR``; the shared ``geometries`` folder beside the project (a checkout); the
copies packaged with the service (``service/examples``, so an installed service has them too).
"""

from __future__ import annotations

import hashlib
import json
import re
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Header, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from ..dependencies import PrincipalDep, SettingsDep
from ..problems import PROBLEM_MEDIA_TYPE, Problem

__all__ = ["ExampleList", "ExampleSummary", "examples_folder", "router"]

PREFIX = "/v1/examples"
router = APIRouter(prefix=PREFIX, tags=["examples"])

_PACKAGED = Path(__file__).resolve().parents[1] / "examples"
_SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "geometries"
#: Example names are file stems; nothing else reaches the file system.
_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")


class ExampleSummary(BaseModel):
    """What an example geometry holds, without its points."""

    name: str = Field(description="The example's name (its file name without `.json`).")
    curves: list[dict[str, Any]] = Field(description="`name`, `kind` and `points` (the "
                                         "number of points) of each curve.")
    points: int = Field(description="Boundary points in all.")
    layers: dict[str, Any] | None = Field(description="The stretched layers asked for "
                                          "(`thickness`, `max_aspect_ratio`), or null "
                                          "for an isotropic (Euler) mesh.")
    tolerance: float | None = Field(description="Spacing tolerance, when the document "
                                    "sets one.")
    href: str = Field(description="Where to get the document.")


class ExampleList(BaseModel):
    """The example geometries, by name."""

    items: list[ExampleSummary]


def examples_folder(examples_dir: Path | None) -> Path:
    """The folder the examples are served from (see the module docstring)."""
    if examples_dir is not None:
        return Path(examples_dir)
    return _SHARED if _SHARED.is_dir() else _PACKAGED


@lru_cache(maxsize=64)
def _read(path: Path, mtime_ns: int) -> tuple[bytes, dict[str, Any]]:
    # Keyed by modification time so an edited example is read again.
    data = path.read_bytes()
    return data, json.loads(data)


def _examples(folder: Path) -> dict[str, Path]:
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.json")) if _NAME.fullmatch(p.stem)}


def _document(path: Path) -> tuple[bytes, dict[str, Any]]:
    return _read(path, path.stat().st_mtime_ns)


def _summary(name: str, document: dict[str, Any]) -> dict[str, Any]:
    curves = [{"name": c.get("name"), "kind": c.get("kind"), "points": len(c.get("points", []))}
              for c in document.get("curves", []) if isinstance(c, dict)]
    return {"name": name, "curves": curves, "points": sum(c["points"] for c in curves),
            "layers": document.get("layers"), "tolerance": document.get("tolerance"),
            "href": f"{PREFIX}/{name}"}


def _problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    reasons = {401: "API key missing or invalid", 404: "No such example",
               422: "Invalid request"}
    return {code: {"description": reasons[code], "content": {PROBLEM_MEDIA_TYPE: {"schema": {
        "$ref": "#/components/schemas/ProblemDocument"}}}} for code in codes}


def _list(folder: Path) -> list[dict[str, Any]]:
    items = []
    for name, path in _examples(folder).items():
        try:
            document = _document(path)[1]
        except (OSError, ValueError):
            continue  # a broken file is no example; the others still are
        if isinstance(document, dict):
            items.append(_summary(name, document))
    return items


@router.get("", response_model=ExampleList, summary="List the example geometries",
            responses=_problem_responses(401, 422))
async def list_examples(settings: SettingsDep, principal: PrincipalDep) -> dict[str, Any]:
    """Every example by name, with its curves (names, kinds, point counts) and layers."""
    return {"items": await run_in_threadpool(_list, examples_folder(settings.examples_dir))}


@router.get("/{name}", summary="Get an example geometry",
            responses={200: {"description": "The `frod.geometry/1` document, as stored.",
                             "content": {"application/json": {"schema": {"type": "object"}}}},
                       304: {"description": "Not modified since the `ETag` you sent."},
                       **_problem_responses(401, 404, 422)})
async def get_example(
    name: str,
    settings: SettingsDep,
    principal: PrincipalDep,
    if_none_match: Annotated[str | None, Header(description="An `ETag` from an earlier "
                                                "response: 304 if the example is unchanged.")]
    = None,
) -> Response:
    """One example geometry document, to edit or to submit as it is."""
    examples = _examples(examples_folder(settings.examples_dir))
    path = examples.get(name) if _NAME.fullmatch(name) else None
    if path is None:
        raise Problem(404, None, f"There is no example {name!r}; GET {PREFIX} lists them.")
    data, _ = await run_in_threadpool(_document, path)
    etag = f'"{hashlib.sha256(data).hexdigest()[:32]}"'
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if if_none_match and etag in [tag.strip().removeprefix("W/") for tag in
                                  if_none_match.split(",")]:
        return Response(status_code=304, headers=headers)
    return Response(data, media_type="application/json", headers=headers)
