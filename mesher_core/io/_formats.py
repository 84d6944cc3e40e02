"""The format registry and the public entry points :func:`write_mesh` and
:func:`mesh_to_bytes`."""

from __future__ import annotations

import io
import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable, Union

from .._mesh import Mesh
from ._common import check_writable
from ._gmsh import write_msh22, write_msh41
from ._json import write_json
from ._openfoam import write_openfoam
from ._su2 import write_su2
from ._vtk import write_legacy_vtk, write_vtu

__all__ = ["FORMATS", "FormatInfo", "format_for_path", "mesh_to_bytes", "write_mesh"]

PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class FormatInfo:
    """How a mesh format is named, stored and served.

    Attributes
    ----------
    name : str
        Key in :data:`FORMATS`, the ``fmt`` argument of :func:`write_mesh`.
    extension : str
        File name extension, with the dot.
    media_type : str
        MIME type to serve the file with. Gmsh and legacy VTK files have no registered
        type: they are ASCII text, so ``text/plain; charset=utf-8`` (browsers show them,
        tools read them). A ``.vtu`` file is XML (``application/xml``), an OpenFOAM case
        a gzip-compressed tar (``application/gzip``).
    binary : bool
        Whether the file holds bytes that are not text: only ``openfoam`` (the ``.vtu``
        writer stores its raw arrays base64-encoded inside the XML).
    description : str
        One line for humans.
    """

    name: str
    extension: str
    media_type: str
    binary: bool
    description: str = ""


_TEXT = "text/plain; charset=utf-8"

#: The supported formats by name; ``msh41`` is the default for ``.msh`` files.
FORMATS: dict[str, FormatInfo] = {
    "msh41": FormatInfo("msh41", ".msh", _TEXT, False, "Gmsh MSH 4.1 ASCII"),
    "msh22": FormatInfo("msh22", ".msh", _TEXT, False, "Gmsh MSH 2.2 ASCII"),
    "vtu": FormatInfo("vtu", ".vtu", "application/xml", False,
                      "VTK XML unstructured grid (base64 binary arrays)"),
    "vtk": FormatInfo("vtk", ".vtk", _TEXT, False, "VTK legacy ASCII, version 4.2"),
    "json": FormatInfo("json", ".json", "application/json", False, "frod.mesh/1 JSON"),
    "openfoam": FormatInfo("openfoam", ".tar.gz", "application/gzip", True,
                           "OpenFOAM polyMesh (ASCII), extruded one cell thick, as .tar.gz"),
    "su2": FormatInfo("su2", ".su2", _TEXT, False, "SU2 native 2-D mesh (ASCII)"),
}

_WRITERS: dict[str, Callable[[Mesh, BinaryIO], None]] = {
    "msh41": write_msh41,
    "msh22": write_msh22,
    "vtu": write_vtu,
    "vtk": write_legacy_vtk,
    "json": write_json,
    "openfoam": write_openfoam,
    "su2": write_su2,
}

_FORMAT_OF_EXTENSION = {".msh": "msh41", ".vtu": "vtu", ".vtk": "vtk", ".json": "json",
                        ".tar.gz": "openfoam", ".su2": "su2"}

#: Buffer of the file a path target is written through (the writers emit many chunks).
_FILE_BUFFER = 1 << 20


def format_for_path(path: PathLike) -> str:
    """The format a file name asks for, from its extension (case-insensitive).

    Parameters
    ----------
    path : str or os.PathLike
        A file name; only its extension matters.

    Returns
    -------
    str
        A key of :data:`FORMATS`: ``.msh`` gives ``msh41``, ``.vtu`` ``vtu``, ``.vtk``
        ``vtk``, ``.json`` ``json``, ``.tar.gz`` ``openfoam`` and ``.su2`` ``su2``.

    Raises
    ------
    ValueError
        For any other extension.
    """
    name = Path(os.fspath(path)).name.lower()
    suffix = ".tar.gz" if name.endswith(".tar.gz") else Path(name).suffix
    try:
        return _FORMAT_OF_EXTENSION[suffix]
    except KeyError:
        known = ", ".join(f"{ext} ({fmt})" for ext, fmt in _FORMAT_OF_EXTENSION.items())
        raise ValueError(f"cannot tell the mesh format of {os.fspath(path)!r} from its extension "
                         f"{suffix or '(none)'!r}: use one of {known}, or give the format "
                         f"explicitly (one of {', '.join(FORMATS)})") from None


def _check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        raise ValueError(f"unknown mesh format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return fmt


def _write_atomically(mesh: Mesh, path: Path, writer: Callable[[Mesh, BinaryIO], None]) -> None:
    """Write next to ``path`` then rename over it, so readers never see half a file.

    The temporary file is created with mode 0o666 so the umask applies as for any new
    file (``tempfile.mkstemp`` would leave it 0o600).
    """
    temporary = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with open(descriptor, "wb", buffering=_FILE_BUFFER) as handle:
            writer(mesh, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_mesh(mesh: Mesh, target: PathLike | BinaryIO, fmt: str | None = None) -> str:
    """Write a mesh to a file or a binary stream.

    Parameters
    ----------
    mesh : Mesh
        The mesh to write.
    target : str, os.PathLike or binary file object
        A path is written atomically (a temporary file in the same directory, then
        :func:`os.replace`). A file object must be opened in binary mode; it is written
        at its current position and left open.
    fmt : str, optional
        A key of :data:`FORMATS`. Required for a file object; for a path it defaults to
        :func:`format_for_path`.

    Returns
    -------
    str
        The format written.

    Raises
    ------
    ValueError
        Unknown format, format not given for a file object, extension unknown, or a mesh
        that cannot be written (non-finite coordinates, bad indices, unwritable curve
        names).
    TypeError
        ``mesh`` is not a Mesh, or ``target`` is a text stream or not writable.
    """
    check_writable(mesh)
    if isinstance(target, (str, os.PathLike)):
        path = Path(target)
        fmt = _check_format(fmt) if fmt is not None else format_for_path(path)
        _write_atomically(mesh, path, _WRITERS[fmt])
        return fmt
    if fmt is None:
        raise ValueError("fmt is required when writing to a file object "
                         f"(one of {', '.join(FORMATS)})")
    _check_format(fmt)
    if isinstance(target, io.TextIOBase):
        raise TypeError("target is a text stream: open the file in binary mode ('wb')")
    if not callable(getattr(target, "write", None)):
        raise TypeError(f"target must be a path or a binary file object, "
                        f"got {type(target).__name__}")
    _WRITERS[fmt](mesh, target)
    return fmt


def mesh_to_bytes(mesh: Mesh, fmt: str) -> bytes:
    """The file contents of ``mesh`` in format ``fmt`` (a key of :data:`FORMATS`)."""
    buffer = io.BytesIO()
    write_mesh(mesh, buffer, fmt)
    return buffer.getvalue()
