"""Solver-ready outputs: the OpenFOAM polyMesh checked by OpenFOAM itself (``checkMesh``,
then ``potentialFoam`` on free-stream conditions), the SU2 file read back by meshio's reader,
and both served by the HTTP service.

The OpenFOAM tests need Debian's ``openfoam`` package (``make solver-tools``, which ``make
test`` runs first); without ``checkMesh`` they skip. Their logs are kept under
``test-artifacts/openfoam/<case>/``.
"""

from __future__ import annotations

import gzip
import io
import os
import re
import shutil
import subprocess
import sys
import tarfile
import warnings
from pathlib import Path

import numpy as np
import pytest

import mesher_core
from mesher_core import Mesh
from mesher_core.io import (DEFAULT_OPENFOAM_SPAN, FORMATS, format_for_path, mesh_to_bytes,
                            write_mesh, write_openfoam)

ROOT = Path(__file__).resolve().parents[1]
CASE_TEMPLATE = Path(__file__).resolve().parent / "data" / "openfoam"
ARTIFACTS = ROOT / "test-artifacts" / "openfoam"
SOLVER_CASES = ("naca0012-euler", "three-element-ns", "naca0012-wake-ns")
POLYMESH_FILES = ("points", "faces", "owner", "neighbour", "boundary")
#: checkMesh failures that stretched layers cause by design (thin cells, sheared faces).
ALLOWED_FAILURES = ("High aspect ratio cells", "non-orthogonal")
#: Where Debian's package keeps OpenFOAM's etc folder, and so its project directory.
DEBIAN_OPENFOAM = Path("/usr/share/openfoam")


def _shared_folder() -> Path:
    beside_project = ROOT.parent / "shared"
    if beside_project.is_dir():
        return beside_project
    return Path(os.environ.get("FROD_SHARED", beside_project))


@pytest.fixture(scope="module")
def solver_meshes() -> dict[str, Mesh]:
    """The three shared geometries of the solver tests, meshed once by the FroD engine."""
    folder = _shared_folder() / "geometries"
    if not folder.is_dir():
        pytest.skip(f"shared geometries not found in {folder} (set FROD_SHARED)")
    return {name: mesher_core.generate(mesher_core.load_geometry(folder / f"{name}.json"))
            for name in SOLVER_CASES}


# ------------------------------------------------------------------ reading the polyMesh

def _unpack(archive: bytes, folder: Path) -> Path:
    with tarfile.open(fileobj=io.BytesIO(archive), mode="r:gz") as tar:
        names = tar.getnames()
        assert all(not n.startswith("/") and ".." not in n.split("/") for n in names), names
        # The "data" filter (Python 3.11.4+) refuses links and special files as well.
        options = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
        tar.extractall(folder, **options)
    return folder / "constant" / "polyMesh"


def _foam_body(text: str) -> str:
    """A polyMesh file without its banner and FoamFile header."""
    header_end = text.index("}", text.index("FoamFile")) + 1
    return re.sub(r"//[^\n]*", "", text[header_end:]).strip()


def _foam_list(path: Path) -> list[str]:
    """The entries of an ASCII list file: ``N ( entry ... )``, one entry a line."""
    body = _foam_body(path.read_text())
    count, _, rest = body.partition("\n")
    entries = rest.strip().removeprefix("(").removesuffix(")").split("\n")
    entries = [e for e in entries if e.strip()]
    assert len(entries) == int(count), f"{path.name}: {int(count)} announced, {len(entries)} read"
    return entries


def _read_polymesh(folder: Path) -> dict:
    points = np.array([e.strip("()").split() for e in _foam_list(folder / "points")], dtype=float)
    faces = [[int(v) for v in re.match(r"(\d+)\((.*)\)", e).group(2).split()]
             for e in _foam_list(folder / "faces")]
    owner = np.array(_foam_list(folder / "owner"), dtype=np.int64)
    neighbour = np.array(_foam_list(folder / "neighbour"), dtype=np.int64)
    body = _foam_body((folder / "boundary").read_text())
    patches = {name: dict(re.findall(r"(\w+)\s+([^;]+);", entries))
               for name, entries in re.findall(r"(\S+)\s*\{([^}]*)\}", body)}
    zones = {}
    if (folder / "faceZones").exists():
        body = _foam_body((folder / "faceZones").read_text())
        for name, labels, flips in re.findall(
                r"(\S+)\s*\{\s*type faceZone;\s*faceLabels\s+List<label> \d+\s*\(([^)]*)\)\s*;"
                r"\s*flipMap\s+List<bool> \d+\s*\(([^)]*)\)\s*;\s*\}", body):
            zones[name] = (np.array(labels.split(), dtype=np.int64),
                           np.array(flips.split(), dtype=np.int64).astype(bool))
    return {"points": points, "faces": faces, "owner": owner, "neighbour": neighbour,
            "patches": patches, "zones": zones}


def _area_vector(points: np.ndarray, face: list[int]) -> np.ndarray:
    """Right-hand area vector of a planar polygon (sum of cross products from its first point)."""
    corners = points[face]
    spokes = corners[1:] - corners[0]
    return 0.5 * np.cross(spokes[:-1], spokes[1:]).sum(axis=0)


def _assert_polymesh_matches(poly: dict, mesh: Mesh, span: float) -> None:
    """Every property OpenFOAM asks of a polyMesh, checked here without OpenFOAM."""
    n, m = mesh.n_points, mesh.n_triangles
    points, faces, owner, neighbour = (poly[k] for k in ("points", "faces", "owner",
                                                         "neighbour"))
    assert np.array_equal(points[:n, :2], mesh.points) and np.array_equal(points[n:, :2],
                                                                          mesh.points)
    assert (points[:n, 2] == 0).all() and (points[n:, 2] == span).all()
    n_internal = len(neighbour)
    assert len(owner) == len(faces) and owner.max() == m - 1
    # Internal faces: owner < neighbour, sorted by owner then neighbour (upper triangular).
    assert (owner[:n_internal] < neighbour).all()
    order = np.lexsort((neighbour, owner[:n_internal]))
    assert np.array_equal(order, np.arange(n_internal))

    centroids = np.column_stack([mesh.points[mesh.triangles].mean(axis=1),
                                 np.full(m, span / 2)])
    closure = np.zeros((m, 3))
    for index, face in enumerate(faces):
        area = _area_vector(points, face)
        centre = points[face].mean(axis=0)
        assert np.dot(centre - centroids[owner[index]], area) > 0, f"face {index} points in"
        closure[owner[index]] += area
        if index < n_internal:
            assert np.dot(centroids[neighbour[index]] - centre, area) > 0
            closure[neighbour[index]] -= area
    assert np.abs(closure).max() < 1e-12 * max(1.0, np.abs(mesh.points).max()) * span, \
        "a cell is not closed"
    # Each cell: three side faces and its two triangles.
    cell_faces = np.bincount(np.concatenate([owner, neighbour]), minlength=m)
    assert (cell_faces == 5).all()

    curves = [c for c in mesh.curve_names if mesh.curve_kinds[c] != "wake"]
    assert list(poly["patches"]) == curves + ["frontAndBack"]
    start = n_internal
    for name in curves:
        patch = poly["patches"][name]
        assert patch["type"] == ("wall" if mesh.curve_kinds[name] == "wall" else "patch")
        assert int(patch["startFace"]) == start
        count = int(patch["nFaces"])
        # The curve's edges in its order (each face turned to point out of its cell).
        assert [sorted(f[:2]) for f in faces[start:start + count]] == \
            [sorted(e) for e in mesh.boundary_edges[name].tolist()]
        start += count
    empty = poly["patches"]["frontAndBack"]
    assert empty["type"] == "empty" and int(empty["nFaces"]) == 2 * m
    assert int(empty["startFace"]) == start and start + 2 * m == len(faces)
    assert all(len(f) == 3 for f in faces[start:]) and all(len(f) == 4 for f in faces[:start])

    wakes = [c for c in mesh.curve_names if mesh.curve_kinds[c] == "wake"]
    assert sorted(poly["zones"]) == sorted(wakes)
    for name in wakes:
        labels, flips = poly["zones"][name]
        assert (labels < n_internal).all(), "wake faces must stay internal"
        edges = mesh.boundary_edges[name]
        assert [sorted(faces[f][:2]) for f in labels] == [sorted(e) for e in edges]
        # The zone's normal points to the right of the curve's direction.
        for face, flip, (a, b) in zip(labels, flips, edges):
            tangent = mesh.points[b] - mesh.points[a]
            right = np.array([tangent[1], -tangent[0], 0.0])
            normal = _area_vector(points, faces[face]) * (-1 if flip else 1)
            assert np.dot(normal, right) > 0


# ------------------------------------------------------------------ the writer on its own

def test_registry_and_extensions():
    assert FORMATS["openfoam"].extension == ".tar.gz"
    assert FORMATS["openfoam"].media_type == "application/gzip" and FORMATS["openfoam"].binary
    assert FORMATS["su2"].extension == ".su2" and not FORMATS["su2"].binary
    assert format_for_path("case/Mesh.TAR.GZ") == "openfoam"
    assert format_for_path("wing.su2") == "su2"
    with pytest.raises(ValueError, match="extension"):
        format_for_path("mesh.gz")


@pytest.mark.parametrize("span", [DEFAULT_OPENFOAM_SPAN, 0.05])
def test_polymesh_of_a_ring_with_a_wake(make_ring_mesh, tmp_path, span):
    mesh = make_ring_mesh(8)
    stream = io.BytesIO()
    write_openfoam(mesh, stream, span=span)
    folder = _unpack(stream.getvalue(), tmp_path)
    assert sorted(p.name for p in folder.iterdir()) == sorted(POLYMESH_FILES + ("faceZones",))
    poly = _read_polymesh(folder)
    _assert_polymesh_matches(poly, mesh, span)
    # The annulus has 32 triangles and 8 + 8 boundary edges: (96 - 16) / 2 shared edges.
    assert len(poly["neighbour"]) == 40
    # Patches named after their kind stand in for the kind's group, which would clash.
    assert "inGroups" not in poly["patches"]["wall"]
    assert "inGroups" not in poly["patches"]["farfield"]
    assert poly["patches"]["frontAndBack"]["inGroups"] == "List<word> 1(empty)"


def test_polymesh_of_a_grid_turns_clockwise_triangles(make_grid_mesh, tmp_path):
    mesh = make_grid_mesh([0.0, 0.3, 1.0], [0.0, 0.5, 0.7, 2.0])
    clockwise = Mesh(mesh.points, mesh.triangles[:, ::-1], mesh.boundary_edges,
                     mesh.curve_kinds)
    poly = _read_polymesh(_unpack(mesh_to_bytes(clockwise, "openfoam"), tmp_path))
    _assert_polymesh_matches(poly, mesh, DEFAULT_OPENFOAM_SPAN)
    assert not poly["zones"] and not (tmp_path / "constant/polyMesh/faceZones").exists()
    # Each patch is in the group of its curve's kind.
    groups = {name: patch["inGroups"] for name, patch in poly["patches"].items()}
    assert groups == {"bottom": "List<word> 1(wall)", "right": "List<word> 1(boundary)",
                      "top": "List<word> 1(farfield)", "left": "List<word> 1(boundary)",
                      "frontAndBack": "List<word> 1(empty)"}


def test_archive_is_reproducible_and_plain(make_ring_mesh, tmp_path):
    mesh = make_ring_mesh(6)
    first, second = mesh_to_bytes(mesh, "openfoam"), mesh_to_bytes(mesh, "openfoam")
    assert first == second
    with tarfile.open(fileobj=io.BytesIO(first), mode="r:gz") as tar:
        members = {info.name: info for info in tar.getmembers()}
    assert set(members) == {"constant", "constant/polyMesh",
                            *(f"constant/polyMesh/{f}" for f in POLYMESH_FILES + ("faceZones",))}
    assert all(info.mtime == 0 and info.uid == 0 for info in members.values())
    text = gzip.decompress(first)
    assert b"\t" not in text and text.isascii()
    write_mesh(mesh, tmp_path / "ring.tar.gz")
    assert (tmp_path / "ring.tar.gz").read_bytes() == first


@pytest.mark.parametrize("change, message", [
    (lambda m: {"span": 0.0}, "span"),
    (lambda m: {"span": float("nan")}, "span"),
    (lambda m: {"mesh": Mesh(m.points, m.triangles, {**m.boundary_edges, "wake": [[0, 1]]},
                             m.curve_kinds)}, "wake"),
    (lambda m: {"mesh": Mesh(m.points, m.triangles,
                             {k: v for k, v in m.boundary_edges.items() if k != "farfield"},
                             {k: v for k, v in m.curve_kinds.items() if k != "farfield"})},
     "belongs to no curve"),
    (lambda m: {"mesh": Mesh(m.points, m.triangles, {**m.boundary_edges, "cut": [[0, 8]]},
                             {**m.curve_kinds, "cut": "boundary"})}, "not an edge of exactly one"),
    (lambda m: {"mesh": Mesh(m.points, m.triangles,
                             {**m.boundary_edges, "frontAndBack": m.boundary_edges["wall"][:1]},
                             {**m.curve_kinds, "frontAndBack": "wall"})}, "frontAndBack"),
    (lambda m: {"mesh": Mesh(m.points, m.triangles,
                             {("inner wall" if k == "wall" else k): v
                              for k, v in m.boundary_edges.items()},
                             {("inner wall" if k == "wall" else k): v
                              for k, v in m.curve_kinds.items()})}, "OpenFOAM"),
    (lambda m: {"mesh": Mesh(np.empty((0, 2)), np.empty((0, 3)), {}, {})}, "no triangles"),
])
def test_openfoam_refuses_what_it_cannot_write(make_ring_mesh, change, message):
    mesh = make_ring_mesh(8)
    arguments = {"mesh": mesh, "span": DEFAULT_OPENFOAM_SPAN, **change(mesh)}
    with pytest.raises(ValueError, match=message):
        write_openfoam(arguments["mesh"], io.BytesIO(), span=arguments["span"])


def test_cli_writes_both_formats(tmp_path):
    geometry = _shared_folder() / "geometries" / "naca0012-euler.json"
    if not geometry.exists():
        pytest.skip(f"{geometry} not found (set FROD_SHARED)")
    frod = [sys.executable, "-m", "mesher_core._cli", "mesh", str(geometry)]
    subprocess.run([*frod, "-o", str(tmp_path / "naca.tar.gz")], check=True, timeout=60)
    subprocess.run([*frod, "-o", str(tmp_path / "naca.txt"), "--format", "su2"], check=True,
                   timeout=60)
    folder = _unpack((tmp_path / "naca.tar.gz").read_bytes(), tmp_path / "case")
    assert {"aerofoil", "farfield"} <= set(_read_polymesh(folder)["patches"])
    assert (tmp_path / "naca.txt").read_text().startswith("NDIME= 2\n")


# ------------------------------------------------------------------ OpenFOAM itself

def _openfoam_environment() -> dict[str, str]:
    """The environment to run OpenFOAM's tools in; skips when they are not installed."""
    if shutil.which("checkMesh") is None or shutil.which("potentialFoam") is None:
        pytest.skip("OpenFOAM's checkMesh/potentialFoam are not on PATH: run `make "
                    "solver-tools` (installs Debian's openfoam package)")
    environment = dict(os.environ)
    # Debian's binaries find their etc/controlDict through WM_PROJECT_DIR, which only its
    # etc/bashrc sets; the rest of that script is not needed to run them.
    project = Path(environment.get("WM_PROJECT_DIR") or DEBIAN_OPENFOAM)
    if not (project / "etc" / "controlDict").is_file():
        pytest.skip(f"checkMesh is installed but OpenFOAM's etc folder is not in {project}/etc "
                    "(set WM_PROJECT_DIR)")
    environment["WM_PROJECT_DIR"] = str(project)
    return environment


def _run_foam(tool: list[str], case: Path, log: Path, environment: dict[str, str]) -> str:
    result = subprocess.run(tool, cwd=case, env=environment, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, timeout=120)
    log.write_text(result.stdout)
    assert result.returncode == 0, f"{tool[0]} exited with {result.returncode}; see {log}"
    return result.stdout


def _check_mesh_failures(output: str) -> list[str]:
    """The checks checkMesh reports as failed (its ``***`` lines)."""
    return [line.strip().lstrip("*") for line in output.splitlines()
            if line.strip().startswith("***")]


@pytest.mark.parametrize("name", SOLVER_CASES)
def test_openfoam_accepts_the_mesh_and_solves_potential_flow(name, solver_meshes, tmp_path):
    environment = _openfoam_environment()
    mesh = solver_meshes[name]
    case = tmp_path / name
    shutil.copytree(CASE_TEMPLATE, case)
    _unpack(mesh_to_bytes(mesh, "openfoam"), case)
    logs = ARTIFACTS / name
    shutil.rmtree(logs, ignore_errors=True)
    logs.mkdir(parents=True)

    report = _run_foam(["checkMesh"], case, logs / "log.checkMesh", environment)
    failures = _check_mesh_failures(report)
    unexpected = [f for f in failures if not any(a in f for a in ALLOWED_FAILURES)]
    assert not unexpected, f"checkMesh failed: {unexpected}"
    failed = re.search(r"Failed (\d+) mesh checks", report)
    assert (int(failed.group(1)) if failed else 0) == len(failures)
    assert ("Mesh OK." in report) == (not failures)
    if name == "naca0012-euler":
        assert "Mesh OK." in report
    # What OpenFOAM read is what was written: prisms, patches and the wake's face zone.
    stats = dict(re.findall(r"^\s+(points|cells|prisms|internal faces|faces):\s+(\d+)",
                            report, flags=re.MULTILINE))
    assert int(stats["points"]) == 2 * mesh.n_points
    assert int(stats["cells"]) == int(stats["prisms"]) == mesh.n_triangles
    n_boundary = sum(len(e) for c, e in mesh.boundary_edges.items()
                     if mesh.curve_kinds[c] != "wake")
    assert int(stats["faces"]) - int(stats["internal faces"]) == n_boundary + 2 * mesh.n_triangles
    assert "Mesh has 2 solution (non-empty) directions" in report
    for curve, edges in mesh.boundary_edges.items():
        assert re.search(rf"^\s+{re.escape(curve)}\s+{len(edges)}\s+\d+\s+ok", report,
                         flags=re.MULTILINE), f"{curve} missing from checkMesh's patches/zones"

    output = _run_foam(["potentialFoam", "-writep"], case, logs / "log.potentialFoam",
                       environment)
    assert output.rstrip().endswith("End"), "potentialFoam did not finish"
    continuity = [float(v) for v in re.findall(r"Continuity error = (\S+)", output)]
    assert continuity and continuity[-1] < 1e-3
    written = (case / "0" / "U").read_text()
    assert "nonuniform List<vector>" in written, "potentialFoam wrote no velocity field"


# ------------------------------------------------------------------ SU2

def test_su2_reads_back_through_meshio(solver_meshes, tmp_path):
    meshio = pytest.importorskip("meshio")
    for name, mesh in solver_meshes.items():
        path = tmp_path / f"{name}.su2"
        write_mesh(mesh, path)
        with warnings.catch_warnings():
            # meshio numbers the markers 1, 2, ... and says so for every named one.
            warnings.simplefilter("ignore")
            read = meshio.read(path, file_format="su2")
        assert np.array_equal(read.points[:, :2], mesh.points)
        blocks = {block.type: (block.data, tags) for block, tags
                  in zip(read.cells, read.cell_data["su2:tag"])}
        assert np.array_equal(blocks["triangle"][0], mesh.triangles)
        lines, tags = blocks["line"]
        for number, curve in enumerate(mesh.curve_names, start=1):
            assert np.array_equal(lines[tags == number], mesh.boundary_edges[curve]), curve
        text = path.read_text()
        assert text.startswith("NDIME= 2\n")
        assert re.findall(r"^MARKER_TAG= (\S+)$", text, flags=re.MULTILINE) == \
            list(mesh.curve_names)
        assert f"NMARK= {len(mesh.curve_names)}\n" in text


def test_su2_refuses_marker_names_su2_cannot_read(square_mesh):
    mesh = Mesh(square_mesh.points, square_mesh.triangles,
                {("top,1" if k == "top" else k): v for k, v in square_mesh.boundary_edges.items()},
                {("top,1" if k == "top" else k): v for k, v in square_mesh.curve_kinds.items()})
    with pytest.raises(ValueError, match="SU2 marker"):
        mesh_to_bytes(mesh, "su2")


# ------------------------------------------------------------------ the service

def test_service_serves_both_formats(tmp_path):
    from service_conftest_helpers import mesher_missing, square_geometry, submit, wait_finished

    from service.app import create_app
    from service.settings import Settings

    if mesher_missing():
        pytest.skip(str(mesher_missing()))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*httpx2")
        from fastapi.testclient import TestClient

    settings = Settings(data_dir=tmp_path / "data", job_start_method="spawn",
                        max_concurrent_jobs=1)
    with TestClient(create_app(settings)) as client:
        job = submit(client, square_geometry()).json()
        done = wait_finished(client, job["id"], timeout=30)
        assert done["status"] == "succeeded", done
        assert {"openfoam", "su2"} <= set(done["links"]["mesh"])

        archive = client.get(done["links"]["mesh"]["openfoam"])
        assert archive.status_code == 200, archive.text
        assert archive.headers["content-type"] == "application/gzip"
        assert archive.headers["content-disposition"] == \
            f'attachment; filename="{job["id"]}.tar.gz"'
        poly = _read_polymesh(_unpack(archive.content, tmp_path / "case"))
        assert {"outer", "hole", "frontAndBack"} == set(poly["patches"])
        assert poly["patches"]["hole"]["type"] == "wall"

        su2 = client.get(f"/v1/mesh-jobs/{job['id']}/mesh", params={"format": "su2"})
        assert su2.status_code == 200, su2.text
        assert su2.headers["content-type"] == "text/plain; charset=utf-8"
        assert su2.headers["content-disposition"] == f'attachment; filename="{job["id"]}.su2"'
        assert su2.text.startswith("NDIME= 2\n")
        assert f"NPOIN= {done['result']['points']}\n" in su2.text

        negotiated = client.get(f"/v1/mesh-jobs/{job['id']}/mesh",
                                headers={"Accept": "application/gzip"})
        assert negotiated.status_code == 200 and negotiated.content == archive.content
