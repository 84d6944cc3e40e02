"""The ``frod`` command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mesher_core as mc

FROD = [sys.executable, "-m", "mesher_core._cli"]


def run(*args, cwd=None):
    return subprocess.run([*FROD, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


@pytest.fixture(scope="module")
def naca(shared_dir):
    return shared_dir / "geometries" / "naca0012-euler.json"


@pytest.mark.parametrize("suffix, fmt", [(".msh", "msh41"), (".vtu", "vtu"), (".vtk", "vtk"),
                                         (".json", "json")])
def test_format_follows_the_extension(tmp_path, naca, suffix, fmt):
    out = tmp_path / f"mesh{suffix}"
    result = run("mesh", naca, "-o", out)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""          # quiet when stderr is not a terminal
    text = out.read_text()
    marker = {"msh41": "$MeshFormat\n4.1", "vtu": "<VTKFile", "vtk": "# vtk DataFile",
              "json": '"frod.mesh/1"'}[fmt]
    assert marker in text


def test_mesh_with_report_and_explicit_format(tmp_path, naca):
    out = tmp_path / "mesh.msh"
    report = tmp_path / "report.json"
    result = run("mesh", naca, "-o", out, "--format", "msh22", "--report", report)
    assert result.returncode == 0, result.stderr
    assert "$MeshFormat\n2.2" in out.read_text()
    data = json.loads(report.read_text())
    mesh = mc.generate(mc.load_geometry(naca))
    assert data["counts"]["triangles"] == mesh.n_triangles   # deterministic mesher


def test_triangle_engine_from_the_command_line(tmp_path, naca):
    pytest.importorskip("triangle")
    out = tmp_path / "mesh.json"
    assert run("mesh", naca, "-o", out, "--engine", "triangle").returncode == 0
    mesh = mc.io.read_json_mesh(out)
    assert mesh.info["engine"] == "triangle"
    assert set(mesh.boundary_edges) == {"farfield", "aerofoil"}


def test_bad_geometry_is_one_line_and_exit_code_2(tmp_path, naca):
    doc = json.loads(naca.read_text())
    doc["curves"][1]["points"][5] = doc["curves"][1]["points"][90]   # the aerofoil crosses itself
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    result = run("mesh", bad, "-o", tmp_path / "x.msh")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "aerofoil" in lines[0], result.stderr
    assert not (tmp_path / "x.msh").exists()


def test_max_triangles_stops_a_mesh_that_would_be_larger(tmp_path, naca):
    result = run("mesh", naca, "-o", tmp_path / "x.msh", "--max-triangles", "1000")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "limit of 1000" in lines[0], result.stderr
    assert not (tmp_path / "x.msh").exists()
    assert run("mesh", naca, "-o", tmp_path / "y.msh", "--max-triangles", "0").returncode == 2
    assert run("mesh", naca, "-o", tmp_path / "y.msh", "--max-triangles", "1000000"
               ).returncode == 0


def test_running_out_of_memory_is_one_line_and_exit_code_1(tmp_path, naca, monkeypatch,
                                                           capsys):
    from mesher_core import _cli

    def exhausted(*args, **kwargs):
        raise MemoryError("triangulation kernel ran out of memory")

    monkeypatch.setattr(mc, "generate", exhausted)
    assert _cli.main(["mesh", str(naca), "-o", str(tmp_path / "x.msh")]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "out of memory" in lines[0] and "--max-triangles" in lines[0]
    assert not (tmp_path / "x.msh").exists()


def test_a_large_mesh_warning_is_one_line_naming_the_option(tmp_path, naca, monkeypatch,
                                                           capsys):
    import warnings

    from mesher_core import _cli

    real = mc.generate

    def announced(*args, **kwargs):
        warnings.warn("about 3.5e+07 triangles in the layers alone; a max_triangles budget "
                      "stops such a mesh at once", mc.LargeMeshWarning, stacklevel=2)
        return real(*args, **kwargs)

    monkeypatch.setattr(mc, "generate", announced)
    assert _cli.main(["mesh", str(naca), "-o", str(tmp_path / "x.msh")]) == 0
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"frod: {naca}: warning: about 3.5e+07")
    assert "--max-triangles N" in lines[0]
    assert (tmp_path / "x.msh").exists()


@pytest.mark.parametrize("args, needle", [
    (["mesh", "missing.json", "-o", "x.msh"], "no such file"),
    (["mesh", "{geometry}", "-o", "x.unknown"], "extension"),
])
def test_usage_errors_exit_2(tmp_path, naca, args, needle):
    args = [a.replace("{geometry}", str(naca)) for a in args]
    result = run(*args, cwd=tmp_path)
    assert result.returncode == 2
    assert needle in result.stderr.lower()


def test_progress_bar_on_a_terminal(tmp_path, naca):
    pty = pytest.importorskip("pty")
    out = tmp_path / "m.msh"
    leader, follower = pty.openpty()
    proc = subprocess.Popen([*FROD, "mesh", str(naca), "-o", str(out)], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    assert proc.wait(timeout=120) == 0
    text = b"".join(chunks).decode()
    assert "rows" in text and "nodes" in text and " s" in text


def test_a_wall_the_layers_mostly_missed_is_named_on_stderr(tmp_path, shared_dir, capsys):
    """A square whose faces alternate 20x in length, layers at aspect ratio 10: the first cell
    is taller than the fine faces are wide, so almost none grows a layer; the mesh is written
    and a one-line note names the wall and the share, as the report's layers.coverage does."""
    source = Path(__file__).parent / "data" / "geometries" / "square-alternating-x20.json"
    document = json.loads(source.read_text())
    document["layers"] = {"thickness": 0.05, "max_aspect_ratio": 10}
    geometry = tmp_path / "square.json"
    geometry.write_text(json.dumps(document))
    report = tmp_path / "report.json"
    from mesher_core import _cli

    assert _cli.main(["mesh", str(geometry), "-o", str(tmp_path / "m.msh"),
                 "--report", str(report)]) == 0
    lines = capsys.readouterr().err.strip().splitlines()
    notes = [line for line in lines if ": note: layers cover" in line]
    assert len(notes) == 1 and "'body'" in notes[0]
    layers = json.loads(report.read_text())["layers"]
    coverage = layers["coverage"]["body"]
    assert coverage["faces"] == 210 and coverage["share"] < 0.1
    assert layers["curves_with_sparse_layers"] == ["body"]
    assert f"{coverage['faces_with_layer']} of 210 faces" in notes[0]
    # the shared layered aerofoil and its wake are covered: no note
    assert _cli.main(["mesh", str(shared_dir / "geometries" / "naca0012-wake-ns.json"), "-o",
                      str(tmp_path / "n.msh")]) == 0
    assert "note:" not in capsys.readouterr().err
