"""Shared fixtures: the shared folder, hand-built meshes, a Gmsh session.

The meshes here are built by hand so that writer and quality tests know every number
in advance and do not depend on the meshing engines.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import pytest

from mesher_core import Mesh


def _shared_folder() -> Path:
    beside_project = Path(__file__).resolve().parents[1].parent / "shared"
    if beside_project.is_dir():
        return beside_project
    return Path(os.environ.get("FROD_SHARED", beside_project))


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The shared folder (docs, geometries): ``../shared`` or ``$FROD_SHARED``."""
    folder = _shared_folder()
    if not folder.is_dir():
        pytest.skip(f"shared folder not found at {folder} (set FROD_SHARED)")
    return folder


def grid_mesh(xs, ys, *, cell_data: Mapping[str, np.ndarray] | None = None,
              info: Mapping[str, object] | None = None) -> Mesh:
    """A structured mesh of the rectangle ``xs x ys``, each cell split by its diagonal.

    Node ``(i, j)`` (at ``xs[i], ys[j]``) has index ``j * len(xs) + i``. Cell ``(i, j)``
    gives triangles ``2 * (j * nx + i)`` = ``(i,j) (i+1,j) (i+1,j+1)`` and ``+ 1`` =
    ``(i,j) (i+1,j+1) (i,j+1)``, both counter-clockwise. Curves, in this order, running
    counter-clockwise around the rectangle: ``bottom`` (wall), ``right`` (boundary),
    ``top`` (farfield), ``left`` (boundary); each has ``nx`` or ``ny`` edges and
    neighbouring curves share their corner node.
    """
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    nx, ny = len(xs) - 1, len(ys) - 1
    gx, gy = np.meshgrid(xs, ys)
    points = np.column_stack([gx.ravel(), gy.ravel()])

    def node(i, j):
        return np.asarray(j) * (nx + 1) + np.asarray(i)

    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    a, b, c, d = node(i, j), node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)
    triangles = np.stack([np.column_stack([a, b, c]), np.column_stack([a, c, d])],
                         axis=1).reshape(-1, 3)

    def chain(nodes):
        nodes = np.asarray(nodes)
        return np.column_stack([nodes[:-1], nodes[1:]])

    boundary = {
        "bottom": chain(node(np.arange(nx + 1), 0)),
        "right": chain(node(nx, np.arange(ny + 1))),
        "top": chain(node(np.arange(nx, -1, -1), ny)),
        "left": chain(node(0, np.arange(ny, -1, -1))),
    }
    kinds = {"bottom": "wall", "right": "boundary", "top": "farfield", "left": "boundary"}
    return Mesh(points, triangles, boundary, kinds, cell_data or {}, info or {})


def ring_mesh(segments: int = 8, radii=(1.0, 1.5, 2.0)) -> Mesh:
    """An annulus: closed curves ``wall`` (inner circle) and ``farfield`` (outer), and
    an open ``wake`` from wall node 0 radially out to node ``segments`` (one edge, inside
    the fluid). Node ``k * segments + s`` is on circle ``k`` at angle ``2 pi s / segments``;
    each ring cell is split into two counter-clockwise triangles.
    """
    angles = 2.0 * np.pi * np.arange(segments) / segments
    points = np.concatenate([np.column_stack([r * np.cos(angles), r * np.sin(angles)])
                             for r in radii])
    triangles = []
    for k in range(len(radii) - 1):
        for s in range(segments):
            t = (s + 1) % segments
            a, b = k * segments + s, k * segments + t
            c, d = (k + 1) * segments + t, (k + 1) * segments + s
            triangles += [(a, c, b), (a, d, c)]
    inner = np.arange(segments)
    outer = (len(radii) - 1) * segments + np.arange(segments)
    boundary = {
        # The fluid lies outside the wall: walk the inner circle clockwise.
        "wall": np.column_stack([inner[::-1], np.roll(inner[::-1], -1)]),
        "farfield": np.column_stack([outer, np.roll(outer, -1)]),
        "wake": np.array([[0, segments]]),
    }
    kinds = {"wall": "wall", "farfield": "farfield", "wake": "wake"}
    return Mesh(points, np.array(triangles), boundary, kinds)


@pytest.fixture
def make_grid_mesh() -> Callable[..., Mesh]:
    """:func:`grid_mesh`, to build rectangles of any size."""
    return grid_mesh


@pytest.fixture
def make_ring_mesh() -> Callable[..., Mesh]:
    """:func:`ring_mesh`, to build annuli of any size."""
    return ring_mesh


@pytest.fixture
def square_mesh() -> Mesh:
    """The unit square as two triangles; four one-edge curves."""
    return grid_mesh([0.0, 1.0], [0.0, 1.0])


@pytest.fixture
def gmsh_api():
    """The ``gmsh`` module, initialised quietly for one test and finalised after it."""
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        yield gmsh
    finally:
        gmsh.finalize()
