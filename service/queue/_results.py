"""Canonical storage form of a finished mesh: one NumPy ``.npz`` archive, no pickles.

A job stores its mesh once in this form (it is what travels from a job process or an RQ
worker to the server); the download formats and the quality report (:func:`mesh_report`) are
made from it on demand.
"""

from __future__ import annotations

import io
import json
from typing import Any, Mapping

import mesher_core
import numpy as np
from mesher_core import Mesh

__all__ = ["mesh_report", "pack_mesh", "unpack_mesh"]

_META = "meta.json"


def _json_safe(info: Mapping[str, Any]) -> dict[str, Any]:
    # Mesh.info is free-form; keep what JSON can carry and say so for the rest.
    safe: dict[str, Any] = {}
    for key, value in info.items():
        if isinstance(value, np.generic):
            value = value.item()
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        try:
            json.dumps(value, allow_nan=False)
        except (TypeError, ValueError):
            value = repr(value)
        safe[str(key)] = value
    return safe


def pack_mesh(mesh: Mesh) -> bytes:
    """Serialise a mesh (uncompressed ``.npz``: writing speed matters more than size here)."""
    arrays: dict[str, np.ndarray] = {"points": mesh.points, "triangles": mesh.triangles}
    curves = list(mesh.boundary_edges)
    cells = list(mesh.cell_data)
    for index, name in enumerate(curves):
        arrays[f"edges_{index}"] = mesh.boundary_edges[name]
    for index, name in enumerate(cells):
        arrays[f"cell_{index}"] = mesh.cell_data[name]
    meta = {"curves": curves, "kinds": [mesh.curve_kinds[n] for n in curves], "cells": cells,
            "info": _json_safe(mesh.info)}
    arrays[_META] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def unpack_mesh(data: bytes) -> Mesh:
    """Rebuild the mesh written by :func:`pack_mesh`."""
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        meta = json.loads(archive[_META].tobytes().decode("utf-8"))
        edges = {name: archive[f"edges_{i}"] for i, name in enumerate(meta["curves"])}
        kinds = dict(zip(meta["curves"], meta["kinds"]))
        cells = {name: archive[f"cell_{i}"] for i, name in enumerate(meta["cells"])}
        return Mesh(points=archive["points"], triangles=archive["triangles"],
                    boundary_edges=edges, curve_kinds=kinds, cell_data=cells, info=meta["info"])


def mesh_report(mesh: Mesh, summary: dict) -> dict:
    """The quality report of a job's mesh: :func:`mesher_core.quality` at the geometry's
    tolerance, plus ``mesher_s`` (both from the job's ``summary``).

    Made when it is first asked for, not by the job: most clients only download the mesh, and
    measuring it took as long as writing it.
    """
    report = dict(mesher_core.quality(mesh, summary["tolerance"]))
    report["mesher_s"] = summary["mesher_s"]
    return report
