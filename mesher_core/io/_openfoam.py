"""OpenFOAM ``polyMesh`` writer: the 2-D mesh extruded one cell thick, packed as ``.tar.gz``.

Layout
------
The archive holds ``constant/polyMesh/{points,faces,owner,neighbour,boundary}`` (and
``faceZones`` when the mesh has ``wake`` curves), ASCII, ready to unpack into a case:

- points: node ``k`` of the mesh is point ``k`` at ``z = 0`` and point ``N + k`` at
  ``z = span``.
- cells: triangle ``t`` is the prism ``t``.
- faces: first the internal faces (one per edge shared by two triangles) in
  upper-triangular order, i.e. sorted by owner then neighbour with owner < neighbour;
  then one patch per ``wall``, ``farfield`` or ``boundary`` curve, in the mesh's curve
  order, with that curve's edges in the curve's order; last the ``empty`` patch
  ``frontAndBack``: the ``z = 0`` triangle of every prism, then the ``z = span`` one.
- every face is ordered so that its right-hand normal points out of its owner.
- patches are named after their curves, of type ``wall`` for walls and ``patch``
  otherwise; the extrusion planes form the ``empty`` patch ``frontAndBack``. Each patch
  is in the patch group of its curve's kind (``wall``, ``farfield``, ``boundary``;
  ``empty`` for ``frontAndBack``), so a case's fields can set the conditions of all
  walls, or all far-field curves, in one entry; a group is left out where a patch has its
  name (OpenFOAM would drop it anyway), the patch's own entry then applies.
- a ``wake`` curve is a ``faceZone`` of its own name holding the internal faces on its
  edges (they stay internal). Its flip map orients the zone to the right of the curve's
  direction: a face's flip flag is set where its normal points to the curve's left.

Each file is formatted in chunks (see :mod:`._text`) into a spooled temporary file, so
only a few megabytes of text are held in memory whatever the mesh size, and then copied
into the tar stream: a tar header needs the member's size before its contents. The
archive is reproducible: members carry time stamp 0 and owner root, and the gzip header
no file name or time.
"""

from __future__ import annotations

import gzip
import re
import tarfile
import tempfile
from typing import BinaryIO, Callable

import numpy as np

from .._mesh import Mesh
from ._common import boundary_lines, check_writable
from ._text import write_rows, write_text

__all__ = ["DEFAULT_OPENFOAM_SPAN", "EMPTY_PATCH", "write_openfoam"]

#: Thickness of the extruded layer of prisms. One length unit: forces and flow rates
#: that a solver reports for the case are then per unit span.
DEFAULT_OPENFOAM_SPAN = 1.0

#: Name of the ``empty`` patch made of the two extrusion planes.
EMPTY_PATCH = "frontAndBack"

#: Names OpenFOAM reads as a single ``word`` (no white space, quotes, brackets or ``;``)
#: that also start like an identifier, as a patch or zone name must to be usable in a
#: case's dictionaries.
_FOAM_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.:+-]*")

#: Text kept in memory per member before it spills to a temporary file.
_SPOOL_BYTES = 16 << 20

_PATCH_TYPES = {"wall": "wall", "farfield": "patch", "boundary": "patch"}

_BANNER = ("/*--------------------------------*- C++ -*----------------------------------*\\\n"
           "  Written by frod (FroD 2-D mesh generator): the 2-D mesh extruded one cell thick\n"
           "\\*---------------------------------------------------------------------------*/\n")
_RULE = "// " + "* " * 37 + "//\n\n"


def _header(foam_class: str, name: str, note: str | None = None) -> str:
    note_line = f'    note        "{note}";\n' if note else ""
    return (f"{_BANNER}FoamFile\n{{\n    version     2.0;\n    format      ascii;\n"
            f"    class       {foam_class};\n{note_line}"
            f'    location    "constant/polyMesh";\n    object      {name};\n}}\n{_RULE}')


class _PolyMesh:
    """The faces, owners and neighbours of the extruded mesh (see the module docstring).

    Attributes
    ----------
    quads : (Q, 4) int64 array
        Point indices of the side faces: the internal ones, then the patches in order.
    quad_owner : (Q,) int64 array
    neighbour : (I,) int64 array
        Neighbour cell of each of the first ``I`` (internal) faces.
    triangles : (M, 3) int64 array
        The mesh's triangles, counter-clockwise.
    patches : list of (name, kind, n_faces)
        The curve patches in face order (``frontAndBack`` is not in it).
    zones : list of (name, face indices, flip flags)
        One per wake curve.
    """

    def __init__(self, mesh: Mesh) -> None:
        if mesh.n_triangles == 0:
            raise ValueError("an OpenFOAM mesh needs at least one cell: the mesh has no "
                             "triangles")
        n_points = mesh.n_points
        triangles = np.asarray(mesh.triangles, dtype=np.int64)
        # The contract says counter-clockwise; turning any clockwise triangle costs nothing
        # and keeps every face normal right if a hand-made mesh gets it wrong.
        clockwise = mesh.areas() < 0
        if clockwise.any():
            triangles = np.where(clockwise[:, None], triangles[:, [0, 2, 1]], triangles)
        self.triangles = triangles

        # Half-edges in each triangle's counter-clockwise direction: their right-hand side
        # is outside the triangle, so the quad (a, b, b', a') has its normal out of it.
        tails = triangles.ravel()
        heads = triangles[:, [1, 2, 0]].ravel()
        cells = np.repeat(np.arange(mesh.n_triangles, dtype=np.int64), 3)
        keys = np.minimum(tails, heads) * n_points + np.maximum(tails, heads)
        order = np.argsort(keys, kind="stable")
        keys, tails, heads, cells = keys[order], tails[order], heads[order], cells[order]
        unique_keys, first, counts = np.unique(keys, return_index=True, return_counts=True)
        if (counts > 2).any():
            a, b = divmod(int(unique_keys[np.argmax(counts > 2)]), n_points)
            raise ValueError(f"edge ({a}, {b}) is shared by more than two triangles: the mesh "
                             "is not a 2-D manifold")

        shared = first[counts == 2]
        # Both half-edges of a shared edge are adjacent after the sort; the owner is the
        # lower-numbered cell and the face follows the owner's half-edge.
        first_is_owner = cells[shared] < cells[shared + 1]
        owner_half = np.where(first_is_owner, shared, shared + 1)
        other_half = np.where(first_is_owner, shared + 1, shared)
        internal_owner = cells[owner_half]
        internal_neighbour = cells[other_half]
        upper = np.lexsort((internal_neighbour, internal_owner))
        owner_half = owner_half[upper]
        self.neighbour = internal_neighbour[upper]
        shared_keys = keys[shared]  # sorted, unlike the faces in upper-triangular order
        face_of_shared = np.empty(len(shared), dtype=np.int64)
        face_of_shared[upper] = np.arange(len(shared), dtype=np.int64)

        lines = boundary_lines(mesh)
        for name in lines.names:
            if not _FOAM_WORD.fullmatch(name) or name == EMPTY_PATCH:
                raise ValueError(f"curve name {name!r} cannot name an OpenFOAM patch or zone: "
                                 f"it must match {_FOAM_WORD.pattern} and not be "
                                 f"{EMPTY_PATCH!r}")
        line_keys = (np.minimum(lines.edges[:, 0], lines.edges[:, 1]) * n_points
                     + np.maximum(lines.edges[:, 0], lines.edges[:, 1]))

        lone = first[counts == 1]
        lone_keys = keys[lone]
        patch_halves, patches, covered = [], [], []
        self.zones = []
        for index, (name, kind) in enumerate(zip(lines.names, lines.kinds)):
            curve_keys = line_keys[lines.offsets[index]:lines.offsets[index + 1]]
            if kind == "wake":
                where = _locate(shared_keys, curve_keys)
                if (where < 0).any():
                    a, b = lines.curve_edges(index)[int(np.argmax(where < 0))]
                    raise ValueError(f"edge ({a}, {b}) of wake curve {name!r} is not shared by "
                                     "two triangles: a wake must lie inside the fluid")
                faces = face_of_shared[where]
                # Flip where the owner lies to the curve's right, i.e. the owner's
                # counter-clockwise half-edge runs against the curve.
                curve_tails = lines.curve_edges(index)[:, 0]
                flips = tails[owner_half[faces]] != curve_tails
                self.zones.append((name, faces, flips))
                continue
            if kind not in _PATCH_TYPES:
                raise ValueError(f"curve {name!r} has kind {kind!r}, which has no OpenFOAM "
                                 f"patch type (expected one of {', '.join(_PATCH_TYPES)} "
                                 "or wake)")
            where = _locate(lone_keys, curve_keys)
            if (where < 0).any():
                a, b = lines.curve_edges(index)[int(np.argmax(where < 0))]
                raise ValueError(f"edge ({a}, {b}) of curve {name!r} is not an edge of exactly "
                                 "one triangle: only wake curves may run inside the fluid")
            patch_halves.append(lone[where])
            patches.append((name, kind, len(where)))
            covered.append(where)
        covered_all = (np.concatenate(covered) if covered else np.empty(0, dtype=np.int64))
        hits = np.bincount(covered_all, minlength=len(lone))
        if (hits != 1).any():
            missed = int(np.argmax(hits != 1))
            a, b = tails[lone[missed]], heads[lone[missed]]
            problem = "belongs to no curve" if hits[missed] == 0 else "is in several curves"
            raise ValueError(f"boundary edge ({a}, {b}) of the mesh {problem}: every edge on "
                             "the edge of the mesh must be in exactly one wall, farfield or "
                             "boundary curve")
        self.patches = patches

        halves = np.concatenate([owner_half, *patch_halves])
        a, b = tails[halves], heads[halves]
        self.quads = np.stack([a, b, b + n_points, a + n_points], axis=1)
        self.quad_owner = cells[halves]

    @property
    def n_internal(self) -> int:
        return len(self.neighbour)

    @property
    def n_faces(self) -> int:
        return len(self.quads) + 2 * len(self.triangles)


def _locate(sorted_keys: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Index of each of ``wanted`` in ``sorted_keys`` (unique), -1 where it is missing."""
    if not len(sorted_keys):
        return np.full(len(wanted), -1, dtype=np.int64)
    where = np.minimum(np.searchsorted(sorted_keys, wanted), len(sorted_keys) - 1)
    return np.where(sorted_keys[where] == wanted, where, -1).astype(np.int64)


# --------------------------------------------------------------------------- the files

def _write_points(mesh: Mesh, span: float, stream: BinaryIO) -> None:
    write_text(stream, _header("vectorField", "points") + f"{2 * mesh.n_points}\n(\n")
    for z in (0.0, span):
        depth = np.full(mesh.n_points, z)
        write_rows(stream, "(%r %r %r)\n", [mesh.points, depth])
    write_text(stream, ")\n")


def _write_faces(poly: _PolyMesh, n_points: int, stream: BinaryIO) -> None:
    write_text(stream, _header("faceList", "faces") + f"{poly.n_faces}\n(\n")
    write_rows(stream, "4(%d %d %d %d)\n", [poly.quads])
    # Seen from +z the triangles turn counter-clockwise: reversed at z = 0 so that the
    # normal points down, out of the cell; as they are at z = span.
    write_rows(stream, "3(%d %d %d)\n", [poly.triangles[:, ::-1]])
    write_rows(stream, "3(%d %d %d)\n", [poly.triangles + n_points])
    write_text(stream, ")\n")


def _write_labels(stream: BinaryIO, header: str, columns: list[np.ndarray]) -> None:
    write_text(stream, header + f"{sum(len(c) for c in columns)}\n(\n")
    for column in columns:
        write_rows(stream, "%d\n", [column])
    write_text(stream, ")\n")


def _write_owner(poly: _PolyMesh, n_points: int, stream: BinaryIO) -> None:
    n_cells = len(poly.triangles)
    note = (f"nPoints:{2 * n_points}  nCells:{n_cells}  nFaces:{poly.n_faces}  "
            f"nInternalFaces:{poly.n_internal}")
    cells = np.arange(n_cells, dtype=np.int64)
    _write_labels(stream, _header("labelList", "owner", note), [poly.quad_owner, cells, cells])


def _write_neighbour(poly: _PolyMesh, n_points: int, stream: BinaryIO) -> None:
    note = (f"nPoints:{2 * n_points}  nCells:{len(poly.triangles)}  nFaces:{poly.n_faces}  "
            f"nInternalFaces:{poly.n_internal}")
    _write_labels(stream, _header("labelList", "neighbour", note), [poly.neighbour])


def _patch_entry(name: str, patch_type: str, group: str | None, n_faces: int,
                 start: int) -> str:
    groups = f"        inGroups        List<word> 1({group});\n" if group else ""
    return (f"    {name}\n    {{\n        type            {patch_type};\n{groups}"
            f"        nFaces          {n_faces};\n        startFace       {start};\n    }}\n")


def _write_boundary(poly: _PolyMesh, stream: BinaryIO) -> None:
    # OpenFOAM drops, with a warning, a group named like a patch: leave such groups out.
    names = {name for name, _, _ in poly.patches}

    def group(kind: str) -> str | None:
        return None if kind in names else kind

    entries = []
    start = poly.n_internal
    for name, kind, n_faces in poly.patches:
        entries.append(_patch_entry(name, _PATCH_TYPES[kind], group(kind), n_faces, start))
        start += n_faces
    entries.append(_patch_entry(EMPTY_PATCH, "empty", group("empty"), 2 * len(poly.triangles),
                                start))
    write_text(stream, _header("polyBoundaryMesh", "boundary")
               + f"{len(entries)}\n(\n" + "".join(entries) + ")\n")


def _write_face_zones(poly: _PolyMesh, stream: BinaryIO) -> None:
    write_text(stream, _header("regIOobject", "faceZones") + f"{len(poly.zones)}\n(\n")
    for name, faces, flips in poly.zones:
        write_text(stream, f"{name}\n{{\n    type faceZone;\nfaceLabels      List<label> "
                           f"{len(faces)}\n(\n")
        write_rows(stream, "%d\n", [faces])
        write_text(stream, f")\n;\nflipMap         List<bool> {len(flips)}\n(\n")
        write_rows(stream, "%d\n", [flips.astype(np.int64)])
        write_text(stream, ")\n;\n}\n")
    write_text(stream, ")\n")


# --------------------------------------------------------------------------- the archive

def _tar_entry(name: str, size: int = 0, directory: bool = False) -> tarfile.TarInfo:
    entry = tarfile.TarInfo(name)
    entry.type = tarfile.DIRTYPE if directory else tarfile.REGTYPE
    entry.mode = 0o755 if directory else 0o644
    entry.size = size
    entry.mtime = 0
    return entry


def _add_member(archive: tarfile.TarFile, name: str,
                write: Callable[[BinaryIO], None]) -> None:
    with tempfile.SpooledTemporaryFile(max_size=_SPOOL_BYTES) as spool:
        write(spool)
        size = spool.tell()
        spool.seek(0)
        archive.addfile(_tar_entry(name, size), spool)


def write_openfoam(mesh: Mesh, stream: BinaryIO,
                   span: float = DEFAULT_OPENFOAM_SPAN) -> None:
    """Write ``mesh`` extruded into prisms as a gzip-compressed tar of an OpenFOAM polyMesh.

    Parameters
    ----------
    mesh : Mesh
        The 2-D mesh. Every edge on the edge of the mesh must belong to exactly one
        ``wall``, ``farfield`` or ``boundary`` curve and every ``wake`` edge must be shared
        by two triangles.
    stream : binary file object
        Receives the archive; it need not be seekable.
    span : float
        Thickness of the layer of prisms, in the mesh's length unit.

    Raises
    ------
    ValueError
        If ``span`` is not a positive finite number, the mesh has no triangles, an edge is
        shared by more than two triangles, the curves do not match the edge of the mesh as
        described above, a curve name is not an OpenFOAM word (or is ``frontAndBack``),
        or the mesh fails :func:`~._common.check_writable`.
    TypeError
        If ``mesh`` is not a Mesh.
    """
    check_writable(mesh)
    span = float(span)
    if not np.isfinite(span) or span <= 0:
        raise ValueError(f"span must be a positive finite length, got {span!r}")
    poly = _PolyMesh(mesh)
    n_points = mesh.n_points
    members: list[tuple[str, Callable[[BinaryIO], None]]] = [
        ("points", lambda out: _write_points(mesh, span, out)),
        ("faces", lambda out: _write_faces(poly, n_points, out)),
        ("owner", lambda out: _write_owner(poly, n_points, out)),
        ("neighbour", lambda out: _write_neighbour(poly, n_points, out)),
        ("boundary", lambda out: _write_boundary(poly, out)),
    ]
    if poly.zones:
        members.append(("faceZones", lambda out: _write_face_zones(poly, out)))
    # Level 1 is seven times faster than zlib's default 6 on these files, for an archive
    # about 13 % larger: compression would otherwise take most of the writing time.
    with gzip.GzipFile(filename="", mode="wb", fileobj=stream, compresslevel=1,
                       mtime=0) as compressed:
        with tarfile.open(fileobj=compressed, mode="w|", format=tarfile.PAX_FORMAT) as archive:
            archive.addfile(_tar_entry("constant", directory=True))
            archive.addfile(_tar_entry("constant/polyMesh", directory=True))
            for name, write in members:
                _add_member(archive, f"constant/polyMesh/{name}", write)
