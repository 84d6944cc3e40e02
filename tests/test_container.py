"""The container image, built and run for real with podman (``make test-container``).

``docker/container_test.py`` bootstraps a Debian base, builds ``docker/Dockerfile``, starts
the image with host networking, meshes ``naca0012-euler`` through it and stops it, then does
the same through ``docker/compose.yaml`` (API, two RQ workers, Redis) with podman-compose;
these tests assert on the report it writes. The first build takes minutes (see the script), so
the tests only run with ``FROD_CONTAINER_TESTS=1``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = [
    pytest.mark.container,
    pytest.mark.skipif(os.environ.get("FROD_CONTAINER_TESTS") != "1",
                       reason="builds a container image: set FROD_CONTAINER_TESTS=1 "
                              "(make test-container)"),
]

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docker" / "container_test.py"
GEOMETRY = "naca0012-euler"


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory, shared_dir: Path) -> dict[str, Any]:
    """Run the script once; its report, or a failure with the tail of its log."""
    path = tmp_path_factory.mktemp("container") / "report.json"
    env = {**os.environ, "FROD_SHARED": str(shared_dir)}
    result = subprocess.run([sys.executable, str(SCRIPT), "--report", str(path)], env=env,
                            capture_output=True, text=True, timeout=3600, check=False)
    if not path.exists():
        pytest.fail(f"no report (exit {result.returncode}):\n{result.stderr[-4000:]}")
    data = json.loads(path.read_text())
    if result.returncode != 0 or "error" in data:
        pytest.fail(f"container test failed: {data.get('error')}\n{result.stderr[-4000:]}")
    return data


def test_job_submitted_with_prefer_wait_finishes_in_one_call(report: dict[str, Any]) -> None:
    assert report["submit"]["status"] == 201
    assert report["submit"]["location"].startswith("/v1/mesh-jobs/")
    assert report["job"]["status"] == "succeeded"
    assert report["job"]["error"] is None


def test_downloaded_msh41_is_the_jobs_mesh(report: dict[str, Any], shared_dir: Path) -> None:
    download, mesh, result = report["download"], report["gmsh"], report["job"]["result"]
    assert download["status"] == 200
    assert download["content_disposition"].startswith("attachment;")
    assert download["content_disposition"].rstrip('"').endswith(".msh")
    assert Path(download["path"]).read_bytes().startswith(b"$MeshFormat\n4.1 ")
    assert mesh["nodes"] == result["points"] > 0
    assert mesh["triangles"] == result["triangles"] > mesh["nodes"]
    curves = [c["name"] for c in
              json.loads((shared_dir / "geometries" / f"{GEOMETRY}.json").read_text())["curves"]]
    assert mesh["physical_groups"] == {**{name: 1 for name in curves}, "fluid": 2}
    assert mesh["boundary_lines"] > len(curves)


def test_runtime_image_is_unprivileged_and_has_no_compiler(report: dict[str, Any]) -> None:
    assert report["uid"] != 0
    assert report["compilers_found"] == []
    assert report["pid1"].endswith("tini")
    assert report["root_fs_read_only"] is True


def test_healthcheck_and_graceful_stop(report: dict[str, Any]) -> None:
    assert report["healthcheck_in_image"] is True
    assert report["healthcheck_rc"] == 0
    assert report["graceful_shutdown"] is True
    assert report["exit_code"] == 0
    assert report["stop_s"] < 15, "SIGTERM should stop the server, not the kill timeout"
    assert report["removed"] is True


def test_compose_stack_meshes_through_rq_workers(report: dict[str, Any]) -> None:
    compose = report["compose"]
    services = sorted(name.split("_")[1] for name in compose["running"])
    assert services == ["api", "redis", "worker", "worker"]
    assert compose["readyz"]["checks"]["redis"] == "ok"
    assert compose["submit"]["status"] == 201
    assert compose["job"]["status"] == "succeeded"
    # Exactly one of the two workers ran the one job, as RQ counts it.
    assert sorted(compose["rq_successful_jobs"].values()) == [0, 1]
    assert compose["gmsh"]["triangles"] == compose["job"]["result"]["triangles"] > 0
    assert compose["gmsh"]["physical_groups"] == report["gmsh"]["physical_groups"]
    assert set(compose["healthcheck_rc"].values()) == {0}
    assert compose["left_behind"] == []
    assert compose["volumes_left_behind"] == []
    assert compose["network_left_behind"] is False
