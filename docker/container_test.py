"""Build the FroD service image with podman, run it, mesh one geometry through it, tear it down.

Everything is done from scratch and is safe to repeat: each step that is already done
(tools installed, base image imported, image layers cached) is skipped on the next run.

1. Tools: ``podman``, ``runc`` and ``debootstrap`` (installed with ``apt-get`` when missing
   and running as root).
2. Podman settings: a ``containers.conf`` in the cache folder, named by ``CONTAINERS_CONF``
   for every podman command (runc as runtime, file and process limits that fit this machine).
3. Base image: a minimal Debian with ``python3`` and ``python3-venv``, made with
   ``debootstrap`` from the APT mirror this machine uses, and imported as
   ``localhost/frod-base:<suite>-<key>`` (no registry is needed).
4. Image: ``podman build --format docker --network host`` of ``docker/Dockerfile`` on that
   base. pip in the build trusts the host's CA bundle (bind-mounted, ``PIP_CERT``) and uses
   the host's package index when one is configured.
5. Container: started with host networking on a free loopback port, read-only root file system;
   the script waits for ``/readyz``, runs the image's HEALTHCHECK, submits
   ``naca0012-euler.json`` with ``Prefer: wait=60``, downloads the MSH 4.1 mesh and reads it
   back with gmsh, then stops (SIGTERM) and removes the container.
6. Compose (unless ``--skip-compose``): ``docker/compose.yaml`` built and started with
   ``podman-compose`` (installed when missing) on a bridge network: Redis (an image made from
   Debian's redis-server, ``docker/redis.Dockerfile``), the API and two RQ workers; the same
   job goes through its API, then ``down -v`` removes it all.

The image is built from a snapshot of the last commit (``git archive HEAD``): other people's
half-done edits in a shared work tree do not break it. ``--source worktree`` builds the work
tree as it is. Run it with the project's virtual environment (it needs ``gmsh``)::

    .venv/bin/python docker/container_test.py --report .cache/container/report.json

Logs of every build and container are kept in ``.cache/container/``.

The report (JSON, also printed on stdout) holds what was observed; ``tests/test_container.py``
asserts on it. Every command run is echoed on stderr with its duration.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CACHE = Path(os.environ.get("FROD_CONTAINER_CACHE", ROOT / ".cache" / "container"))
IMAGE = os.environ.get("FROD_CONTAINER_IMAGE", "localhost/frod:container-test")
BUILD_STAGE_IMAGE = "localhost/frod-build-stage:container-test"
REDIS_IMAGE = "localhost/frod-redis:container-test"
RQ_WORKER_COUNTS = ("import json, os, redis, rq; "
                    "c = redis.Redis.from_url(os.environ['FROD_REDIS_URL']); "
                    "print(json.dumps({w.name: w.successful_job_count "
                    "for w in rq.Worker.all(connection=c)}))")
TEST_LABEL = "io.frod.container-test"
GEOMETRY_NAME = "naca0012-euler"
HOST_CA_BUNDLE = Path("/etc/ssl/certs/ca-certificates.crt")
BUILD_CA_PATH = "/etc/ssl/certs/host-ca.crt"
REQUIRED_TOOLS = ("podman", "runc", "debootstrap")
BASE_PACKAGES = ("python3", "python3-venv", "ca-certificates")
# nofile/nproc limits that podman's defaults exceed on this machine; runc instead of crun.
CONTAINERS_CONF_TEXT = """\
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]

[engine]
runtime = "runc"
"""


class ContainerTestError(RuntimeError):
    """A step of the container test failed; the message says which and why."""


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def run(cmd: list[str], *, check: bool = True, capture: bool = False, timeout: float = 1800,
        stdin: Any = None, quiet: bool = False, output: Path | None = None,
        env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``cmd`` with the podman settings in the environment, echoing it and its duration.

    Its output is captured (``capture``), written to the file ``output``, or else shown on
    stderr, so that stdout carries the report only.
    """
    if not quiet:
        log("$ " + " ".join(cmd) + (f"  > {output}" if output else ""))
    started = time.monotonic()
    sink = output.open("w") if output else None
    try:
        result = subprocess.run(
            cmd, check=False, text=True, timeout=timeout, stdin=stdin,
            env={**_podman_env(), **(env or {})},
            stdout=subprocess.PIPE if capture else (sink or sys.stderr),
            stderr=subprocess.PIPE if capture else (subprocess.STDOUT if sink else sys.stderr))
    finally:
        if sink:
            sink.close()
    if not quiet:
        log(f"  -> exit {result.returncode} in {time.monotonic() - started:.1f} s")
    if check and result.returncode != 0:
        if capture:
            detail = (result.stderr or "").strip()[-3000:]
        elif output:
            detail = output.read_text()[-3000:]
        else:
            detail = ""
        raise ContainerTestError(f"command failed ({result.returncode}): {' '.join(cmd)}\n{detail}")
    return result


def _podman_env() -> dict[str, str]:
    return {**os.environ, "CONTAINERS_CONF": str(CACHE / "containers.conf")}


# ---------------------------------------------------------------------------------------------
# Steps 1-2: tools and podman settings
# ---------------------------------------------------------------------------------------------

def ensure_tools(tools: tuple[str, ...] = REQUIRED_TOOLS) -> None:
    """Install the Debian packages of the ``tools`` (commands of the same name) when missing."""
    missing = [tool for tool in tools if shutil.which(tool) is None]
    if not missing:
        return
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        raise ContainerTestError(f"missing tools {missing}: install them "
                                 f"(apt-get install -y {' '.join(missing)})")
    run(["apt-get", "update", "-q"])
    run(["apt-get", "install", "-y", "-q", *missing])


def write_containers_conf() -> None:
    CACHE.mkdir(parents=True, exist_ok=True)
    conf = CACHE / "containers.conf"
    if not conf.exists() or conf.read_text() != CONTAINERS_CONF_TEXT:
        conf.write_text(CONTAINERS_CONF_TEXT)


# ---------------------------------------------------------------------------------------------
# Step 3: base image from debootstrap
# ---------------------------------------------------------------------------------------------

def host_debian_mirror() -> tuple[str, str, str | None]:
    """The Debian mirror URL, release suite and security mirror this machine's APT uses.

    ``FROD_DEBIAN_MIRROR`` and ``FROD_DEBIAN_SUITE`` override what is found in
    ``/etc/apt/sources.list.d/*.sources`` (deb822) and ``/etc/apt/sources.list``.
    """
    entries: list[tuple[str, list[str]]] = []
    for path in sorted(Path("/etc/apt/sources.list.d").glob("*.sources")):
        for stanza in re.split(r"\n\s*\n", path.read_text()):
            fields = dict(re.findall(r"^([A-Za-z-]+):\s*(.+)$", stanza, flags=re.M))
            if fields.get("Types", "deb").split()[0] == "deb" and "URIs" in fields:
                entries.append((fields["URIs"].split()[0], fields.get("Suites", "").split()))
    listing = Path("/etc/apt/sources.list")
    if listing.exists():
        for line in listing.read_text().splitlines():
            match = re.match(r"^deb\s+(?:\[[^]]*\]\s+)?(\S+)\s+(\S+)", line)
            if match:
                entries.append((match.group(1), [match.group(2)]))
    release = next(((url, suites[0]) for url, suites in entries
                    if suites and not suites[0].endswith(("-security", "-updates", "-backports"))
                    and "debian" in url), None)
    security = next((url for url, suites in entries
                     if suites and suites[0].endswith("-security")), None)
    mirror = os.environ.get("FROD_DEBIAN_MIRROR") or (release[0] if release else None)
    suite = os.environ.get("FROD_DEBIAN_SUITE") or (release[1] if release else None)
    if not mirror or not suite:
        raise ContainerTestError("no Debian mirror in /etc/apt; set FROD_DEBIAN_MIRROR and "
                                 "FROD_DEBIAN_SUITE")
    return mirror.rstrip("/"), suite, security


def ensure_base_image() -> tuple[str, float]:
    """Import (debootstrapping first when needed) the base image; return its name and the time."""
    mirror, suite, security = host_debian_mirror()
    key = hashlib.sha256(json.dumps([mirror, suite, security, BASE_PACKAGES]).encode()
                         ).hexdigest()[:10]
    tag = f"localhost/frod-base:{suite}-{key}"
    started = time.monotonic()
    if run(["podman", "image", "exists", tag], check=False).returncode == 0:
        return tag, 0.0
    if os.geteuid() != 0:
        raise ContainerTestError("debootstrap needs root")
    rootfs = CACHE / f"rootfs-{suite}-{key}"
    if not (rootfs / ".frod-complete").exists():
        partial = rootfs.with_name(rootfs.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        shutil.rmtree(rootfs, ignore_errors=True)
        run(["debootstrap", "--variant=minbase", f"--include={','.join(BASE_PACKAGES)}",
             suite, str(partial), mirror], timeout=1800, output=CACHE / "debootstrap.log")
        sources = [f"deb {mirror} {suite} main", f"deb {mirror} {suite}-updates main"]
        if security:
            sources.append(f"deb {security.rstrip('/')} {suite}-security main")
        (partial / "etc/apt/sources.list").write_text("\n".join(sources) + "\n")
        for cache in ("var/cache/apt/archives", "var/lib/apt/lists"):
            for item in (partial / cache).glob("*"):
                if item.is_file():
                    item.unlink()
        partial.rename(rootfs)
        (rootfs / ".frod-complete").write_text(tag + "\n")
    log(f"$ tar -C {rootfs} --exclude=./.frod-complete -c . | podman import - {tag}")
    tar = subprocess.Popen(["tar", "-C", str(rootfs), "--exclude=./.frod-complete", "-c", "."],
                           stdout=subprocess.PIPE)
    try:
        run(["podman", "import", "--change", 'CMD ["/bin/bash"]', "-", tag], stdin=tar.stdout,
            quiet=True)
    finally:
        tar.stdout.close()
        if tar.wait() != 0:
            raise ContainerTestError("tar of the base root file system failed")
    return tag, time.monotonic() - started


# ---------------------------------------------------------------------------------------------
# Step 4: image
# ---------------------------------------------------------------------------------------------

def host_pip_index() -> str | None:
    """The host's pip index URL when one is configured and reachable over HTTP(S)."""
    url = os.environ.get("PIP_INDEX_URL")
    if not url:
        listed = subprocess.run([sys.executable, "-m", "pip", "config", "list"],
                                capture_output=True, text=True, check=False).stdout
        match = re.search(r"^[\w:.-]*\.index-url='([^']+)'", listed, flags=re.M)
        url = match.group(1) if match else None
    # file:// indexes (local wheel folders) do not exist inside the build.
    return url if url and url.startswith(("http://", "https://")) else None


def source_tree(which: str) -> Path:
    """The tree to build from: the work tree as it is, or a snapshot of the last commit.

    The snapshot (``git archive HEAD``, kept in the cache per commit) leaves out uncommitted
    edits, which in a tree that several people edit at once may be half done.
    """
    if which == "worktree":
        return ROOT
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                            text=True, check=False).stdout.strip()
    if not commit:
        raise ContainerTestError(f"{ROOT} is not a git checkout: use --source worktree")
    snapshot = CACHE / f"source-{commit[:12]}"
    if not (snapshot / ".frod-complete").exists():
        for old in CACHE.glob("source-*"):
            shutil.rmtree(old, ignore_errors=True)
        snapshot.mkdir(parents=True)
        log(f"$ git archive HEAD | tar -x -C {snapshot}")
        archive = subprocess.Popen(["git", "-C", str(ROOT), "archive", "HEAD"],
                                   stdout=subprocess.PIPE)
        try:
            subprocess.run(["tar", "-x", "-C", str(snapshot)], stdin=archive.stdout, check=True)
        finally:
            archive.stdout.close()
            if archive.wait() != 0:
                raise ContainerTestError("git archive HEAD failed")
        (snapshot / ".frod-complete").write_text(commit + "\n")
    return snapshot


def build_image(base: str, source: Path) -> float:
    args = ["--format", "docker", "--network", "host", "--pull=never", "--layers",
            "-f", str(source / "docker/Dockerfile"),
            "--ignorefile", str(source / "docker/Dockerfile.dockerignore"),
            "--build-arg", f"BASE={base}"]
    if HOST_CA_BUNDLE.exists():
        args += ["--volume", f"{HOST_CA_BUNDLE}:{BUILD_CA_PATH}:ro",
                 "--build-arg", f"PIP_CERT={BUILD_CA_PATH}"]
    index = host_pip_index()
    if index:
        args += ["--build-arg", f"PIP_INDEX_URL={index}"]
    started = time.monotonic()
    run(["podman", "build", *args, "-t", IMAGE, str(source)], timeout=3600,
        output=CACHE / "build.log")
    elapsed = time.monotonic() - started
    keep_build_stage(args, source, f"{BUILD_STAGE_IMAGE}-image")
    return elapsed


def keep_build_stage(args: list[str], source: Path, tag: str,
                     env: dict[str, str] | None = None) -> None:
    """Tag the build stage of the image just built, then prune superseded frod images.

    Each rebuild leaves the previous runtime image and build stage untagged. Pruning those
    would also drop the layer cache of the current build stage unless that stage holds a tag:
    the build is repeated up to that stage with the same ``args`` (all cached) to give it one.
    """
    run(["podman", "build", *args, "--target", "build", "-t", tag, str(source)], env=env,
        output=CACHE / "build-stage.log", quiet=True)
    for label in ("io.frod.stage=build", "org.opencontainers.image.title=frod"):
        run(["podman", "image", "prune", "-f", "--filter", f"label={label}"], capture=True,
            quiet=True)


# ---------------------------------------------------------------------------------------------
# Step 5: container
# ---------------------------------------------------------------------------------------------

def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def remove_leftover_containers() -> None:
    """Remove containers that an interrupted earlier run of this script left behind."""
    ids = run(["podman", "ps", "-a", "-q", "--filter", f"label={TEST_LABEL}"],
              capture=True).stdout.split()
    if ids:
        run(["podman", "rm", "-f", "-v", *ids])


def http(method: str, url: str, body: bytes | None = None, headers: dict[str, str] | None = None,
         timeout: float = 10) -> tuple[int, dict[str, str], bytes]:
    request = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            return response.status, {k.lower(): v for k, v in response.headers.items()}, \
                response.read()
    except urllib.error.HTTPError as error:
        return error.code, {k.lower(): v for k, v in error.headers.items()}, error.read()


def wait_ready(name: str, base_url: str, timeout: float = 90) -> float:
    started = time.monotonic()
    while time.monotonic() - started < timeout:
        running = run(["podman", "inspect", "--format", "{{.State.Running}}", name],
                      capture=True, quiet=True).stdout.strip()
        if running != "true":
            logs = run(["podman", "logs", name], capture=True, check=False, quiet=True)
            raise ContainerTestError(f"container exited before ready:\n{logs.stdout}{logs.stderr}")
        try:
            status, _, _ = http("GET", base_url + "/readyz", timeout=2)
            if status == 200:
                return time.monotonic() - started
        except OSError:
            pass
        time.sleep(0.3)
    raise ContainerTestError(f"/readyz did not answer 200 within {timeout} s")


def read_msh(path: Path) -> dict[str, Any]:
    """Nodes, triangles, boundary lines and physical group names of a mesh file, read by gmsh."""
    import gmsh

    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        node_tags, _, _ = gmsh.model.mesh.getNodes()
        triangle_tags, _ = gmsh.model.mesh.getElementsByType(2)
        line_tags, _ = gmsh.model.mesh.getElementsByType(1)
        groups = {gmsh.model.getPhysicalName(dim, tag): dim
                  for dim, tag in gmsh.model.getPhysicalGroups()}
        return {"nodes": len(node_tags), "triangles": len(triangle_tags),
                "boundary_lines": len(line_tags), "physical_groups": groups}
    finally:
        gmsh.finalize()


def mesh_through(base_url: str, target: Path) -> dict[str, Any]:
    """Submit the test geometry with ``Prefer: wait=60``, download its MSH 4.1 and read it back."""
    geometry = shared_geometry(GEOMETRY_NAME)
    started = time.monotonic()
    status, headers, body = http("POST", base_url + "/v1/mesh-jobs", geometry.read_bytes(),
                                 {"Content-Type": "application/json", "Prefer": "wait=60"},
                                 timeout=75)
    found: dict[str, Any] = {"submit": {"status": status,
                                        "seconds": round(time.monotonic() - started, 2),
                                        "location": headers.get("location")}}
    if status not in (200, 201, 202):
        raise ContainerTestError(f"POST /v1/mesh-jobs answered {status}: {body[:500]!r}")
    job = json.loads(body)
    found["job"] = {"status": job["status"], "result": job.get("result"),
                    "error": job.get("error")}
    if job["status"] != "succeeded":
        raise ContainerTestError(f"job did not succeed: {json.dumps(job)[:1000]}")

    status, headers, mesh = http("GET", base_url + job["links"]["mesh"]["msh41"], timeout=30)
    target.write_bytes(mesh)
    found["download"] = {"status": status, "bytes": len(mesh),
                         "content_type": headers.get("content-type"),
                         "content_disposition": headers.get("content-disposition"),
                         "path": str(target)}
    if status != 200:
        raise ContainerTestError(f"mesh download answered {status}")
    found["gmsh"] = read_msh(target)
    found["geometry_curves"] = [c["name"] for c in json.loads(geometry.read_text())["curves"]]
    return found


def exercise_container(report: dict[str, Any]) -> None:
    port = free_port()
    name = f"frod-container-test-{port}"
    base_url = f"http://127.0.0.1:{port}"
    report["container"] = {"name": name, "port": port}
    # The image is self-contained (tini is PID 1), so no `--init`; the automatic health timer
    # needs systemd, absent here: the HEALTHCHECK is run on demand with `podman healthcheck run`.
    run(["podman", "run", "-d", "--name", name, "--label", f"{TEST_LABEL}=1",
         "--network", "host", "--read-only", "--tmpfs", "/tmp", "--health-interval", "disable",
         "-e", f"FROD_HEALTH_URL={base_url}/readyz", "-e", "FROD_MAX_CONCURRENT_JOBS=2",
         IMAGE, "serve", "--host", "127.0.0.1", "--port", str(port)])
    try:
        report["ready_s"] = round(wait_ready(name, base_url), 2)
        report["healthcheck_rc"] = run(["podman", "healthcheck", "run", name],
                                       check=False).returncode
        report["uid"] = int(run(["podman", "exec", name, "id", "-u"], capture=True).stdout)
        report["pid1"] = run(["podman", "exec", name, "cat", "/proc/1/cmdline"],
                             capture=True).stdout.split("\0")[0]
        report["compilers_found"] = run(
            ["podman", "exec", name, "sh", "-c", "command -v gcc cc g++ c++ clang || true"],
            capture=True).stdout.split()
        # As root, so that only the read-only mount (not file ownership) can refuse the write.
        probe = run(["podman", "exec", "--user", "root", name, "touch", "/opt/frod/probe"],
                    check=False, capture=True)
        report["root_fs_read_only"] = probe.returncode != 0 and "Read-only" in probe.stderr

        report.update(mesh_through(base_url, CACHE / f"{GEOMETRY_NAME}.msh"))
    finally:
        stop_and_remove(name, report)


def stop_and_remove(name: str, report: dict[str, Any]) -> None:
    if run(["podman", "container", "exists", name], check=False).returncode != 0:
        return
    started = time.monotonic()
    run(["podman", "stop", "-t", "20", name], check=False)
    report["stop_s"] = round(time.monotonic() - started, 2)
    report["exit_code"] = int(run(["podman", "inspect", "--format", "{{.State.ExitCode}}", name],
                                  capture=True).stdout)
    logs = run(["podman", "logs", name], capture=True, check=False)
    report["graceful_shutdown"] = "Application shutdown complete" in logs.stdout + logs.stderr
    (CACHE / "container.log").write_text(logs.stdout + logs.stderr)
    run(["podman", "rm", "-f", "-v", name])
    report["removed"] = run(["podman", "container", "exists", name], check=False).returncode != 0


# ---------------------------------------------------------------------------------------------
# Step 6: compose (api, two RQ workers, Redis)
# ---------------------------------------------------------------------------------------------

def local_extra_ca_certificates() -> str:
    """PEM text of the CAs this machine adds to Debian's bundle (a TLS-inspecting proxy's)."""
    folder = Path("/usr/local/share/ca-certificates")
    return "".join(path.read_text() for path in sorted(folder.rglob("*.crt"))) \
        if folder.is_dir() else ""


def exercise_compose(base_image: str, source: Path, report: dict[str, Any]) -> None:
    """Build and start ``docker/compose.yaml`` with podman-compose; mesh through its API."""
    compose_file = str(source / "docker/compose.yaml")
    project = "frod-container-test"
    port = free_port()
    section: dict[str, Any] = {"project": project, "port": port}
    report["compose"] = section
    started = time.monotonic()
    run(["podman", "build", "--format", "docker", "--network", "host", "--pull=never",
         "--build-arg", f"BASE={base_image}", "-f", str(source / "docker/redis.Dockerfile"),
         "-t", REDIS_IMAGE, str(source / "docker")], output=CACHE / "redis-build.log")
    section["redis_build_s"] = round(time.monotonic() - started, 1)
    # BUILDAH_FORMAT keeps the HEALTHCHECK, which OCI images drop.
    env = {"FROD_BASE_IMAGE": base_image, "FROD_REDIS_IMAGE": REDIS_IMAGE,
           "FROD_API_PORT": str(port), "BUILDAH_FORMAT": "docker"}
    compose = ["podman-compose", "-f", compose_file, "-p", project]
    run(compose + ["down", "-v"], env=env, check=False, output=CACHE / "compose-down.log")
    # podman-compose 1.0 cannot bind-mount the CA bundle into a build: the extra certificates
    # travel as PEM text instead, the Dockerfile's other PIP_CERT form.
    build_args = []
    if local_extra_ca_certificates():
        build_args += ["--build-arg", f"PIP_CERT={local_extra_ca_certificates()}"]
    if host_pip_index():
        build_args += ["--build-arg", f"PIP_INDEX_URL={host_pip_index()}"]
    started = time.monotonic()
    log(f"$ {' '.join(compose)} build --build-arg PIP_CERT=<PEM text> api")
    run(compose + ["build", *build_args, "api"], env=env, output=CACHE / "compose-build.log",
        timeout=3600, quiet=True)
    section["build_s"] = round(time.monotonic() - started, 1)
    log(f"  -> exit 0 in {section['build_s']} s  (output: {CACHE / 'compose-build.log'})")
    # The arguments podman-compose gave podman build, so that the stage comes from its cache.
    keep_build_stage(["-f", str(source / "docker/Dockerfile"),
                      "--build-arg", f"BASE={base_image}", *build_args], source,
                     f"{BUILD_STAGE_IMAGE}-compose", env=env)
    volumes_before = volume_names()
    try:
        # Named services: podman-compose 1.0 ignores `profiles` and would start `embedded` too.
        run(compose + ["up", "-d", "--no-build", "redis", "api", "worker"], env=env,
            output=CACHE / "compose-up.log")
        names = run(["podman", "ps", "--filter", f"label=io.podman.compose.project={project}",
                     "--format", "{{.Names}}"], capture=True).stdout.split()
        section["running"] = sorted(names)
        api = next((n for n in names if "_api_" in n), None)
        if api is None:
            raise ContainerTestError(f"compose started no api container: {names}")
        base_url = f"http://127.0.0.1:{port}"
        section["ready_s"] = round(wait_ready(api, base_url), 2)
        section["readyz"] = json.loads(http("GET", base_url + "/readyz")[2])
        section.update(mesh_through(base_url, CACHE / f"{GEOMETRY_NAME}-compose.msh"))
        workers = [n for n in names if "_worker_" in n]
        section["healthcheck_rc"] = {
            name: run(["podman", "healthcheck", "run", name], check=False).returncode
            for name in [api, *workers]}
        # Which workers ran jobs, as RQ itself counts them in Redis.
        section["rq_successful_jobs"] = json.loads(run(
            ["podman", "exec", workers[0], "python", "-c", RQ_WORKER_COUNTS], capture=True).stdout)
    finally:
        tear_down_compose(compose, project, env, section, volumes_before)


def volume_names() -> list[str]:
    return run(["podman", "volume", "ls", "-q"], capture=True, quiet=True).stdout.split()


def tear_down_compose(compose: list[str], project: str, env: dict[str, str],
                      section: dict[str, Any], volumes_before: list[str]) -> None:
    """Stop the stack (SIGTERM first), keep its logs, remove it with every volume and network."""
    label = f"label=io.podman.compose.project={project}"
    names = run(["podman", "ps", "-a", "--filter", label, "--format", "{{.Names}}"],
                capture=True, check=False).stdout.split()
    if names:
        run(["podman", "stop", "-t", "30", *names], check=False, capture=True)
    logs = []
    for name in names:
        result = run(["podman", "logs", name], capture=True, check=False, quiet=True)
        logs.append(f"==> {name} <==\n{result.stdout}{result.stderr}")
    (CACHE / "compose.log").write_text("\n".join(logs))
    # podman-compose 1.0's `down -v` removes the named volumes but neither the anonymous ones
    # (the image's VOLUME) nor the network.
    if names:
        run(["podman", "rm", "-f", "-v", *names], check=False, capture=True)
    run(compose + ["down", "-v"], env=env, check=False, output=CACHE / "compose-down.log")
    run(["podman", "network", "rm", "-f", f"{project}_default"], check=False, capture=True)
    section["left_behind"] = run(["podman", "ps", "-a", "-q", "--filter", label],
                                 capture=True, check=False).stdout.split()
    section["volumes_left_behind"] = sorted(set(volume_names()) - set(volumes_before))
    section["network_left_behind"] = run(
        ["podman", "network", "exists", f"{project}_default"], check=False).returncode == 0


def shared_geometry(name: str) -> Path:
    shared = Path(os.environ["FROD_SHARED"]) if os.environ.get("FROD_SHARED") else \
        ROOT.parent / "shared"
    path = shared / "geometries" / f"{name}.json"
    if not path.exists():
        fallback = ROOT.parent / "shared" / "geometries" / f"{name}.json"
        path = fallback if fallback.exists() else path
    if not path.exists():
        raise ContainerTestError(f"geometry not found: {path}")
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--report", type=Path, help="also write the JSON report to this file")
    parser.add_argument("--source", choices=("head", "worktree"),
                        default=os.environ.get("FROD_CONTAINER_SOURCE", "head"),
                        help="build the last commit (default; $FROD_CONTAINER_SOURCE) or the "
                             "work tree with its uncommitted changes")
    parser.add_argument("--skip-compose", action="store_true",
                        help="do not build and run docker/compose.yaml")
    parser.add_argument("--remove-image", action="store_true",
                        help="remove the built image afterwards (the base image is kept)")
    args = parser.parse_args(argv)
    report: dict[str, Any] = {"image": IMAGE}
    started = time.monotonic()
    code = 0
    try:
        ensure_tools()
        write_containers_conf()
        report["base_image"], report["base_s"] = ensure_base_image()
        report["base_s"] = round(report["base_s"], 1)
        source = source_tree(args.source)
        report["source"] = str(source)
        report["build_s"] = round(build_image(report["base_image"], source), 1)
        report["image_size"] = run(["podman", "image", "inspect", "--format", "{{.Size}}", IMAGE],
                                   capture=True).stdout.strip()
        report["healthcheck_in_image"] = run(
            ["podman", "image", "inspect", "--format", "{{json .Config.Healthcheck}}", IMAGE],
            capture=True).stdout.strip() not in ("", "null")
        remove_leftover_containers()
        exercise_container(report)
        if not args.skip_compose:
            ensure_tools(("podman-compose",))
            exercise_compose(report["base_image"], source, report)
        if args.remove_image:
            run(["podman", "rmi", IMAGE], check=False)
    except (ContainerTestError, subprocess.TimeoutExpired, OSError) as error:
        report["error"] = str(error)
        log(f"FAILED: {error}")
        code = 1
    report["total_s"] = round(time.monotonic() - started, 1)
    text = json.dumps(report, indent=2)
    if args.report:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(text + "\n")
    print(text)
    return code


if __name__ == "__main__":
    sys.exit(main())
