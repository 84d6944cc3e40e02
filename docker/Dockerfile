# syntax=docker/dockerfile:1
# FroD meshing service image. Build from the repository root:
#   docker build -f docker/Dockerfile -t frod .
# Run (embedded backend, jobs kept in a volume):
#   docker run -p 8000:8000 -v frod-data:/var/lib/frod frod
# With podman/buildah keep the HEALTHCHECK by building in Docker format (`--format docker`);
# docker/container_test.py builds and runs the image that way from a locally bootstrapped base.
#
# Build arguments:
#   BASE           Debian-based image with CPython >= 3.11 and its venv module. Default
#                  python:3.11-slim-bookworm; a debootstrapped Debian 12 with python3 and
#                  python3-venv works too (the C headers are added in the build stage when missing).
#   PIP_CERT       optional extra CA certificate(s) for pip (a TLS-inspecting proxy), either PEM text
#                  (--build-arg PIP_CERT="$(cat corporate-ca.pem)") or the path of a PEM file inside
#                  the build, e.g. one bind-mounted with `podman build --volume`. Added to the base's
#                  CA bundle, in the build stage only.
#   PIP_INDEX_URL  optional package index for pip in the build stage (default: PyPI).

ARG BASE=python:3.11-slim-bookworm

# ---- pip settings for the build stage: the base's CA bundle plus PIP_CERT, the index ----
# A stage of its own, so that the build stage never declares these arguments: declared, they
# would be set (even when empty) as environment variables that pip reads in every step.
FROM ${BASE} AS pip-config
ARG PIP_CERT=""
ARG PIP_INDEX_URL=""
RUN mkdir -p /pip-config \
 && if [ -f /etc/ssl/certs/ca-certificates.crt ]; then \
        cp /etc/ssl/certs/ca-certificates.crt /pip-config/ca-bundle.pem; \
    else : > /pip-config/ca-bundle.pem; fi \
 && case "$PIP_CERT" in \
        "") ;; \
        -----BEGIN*) printf '%s\n' "$PIP_CERT" >> /pip-config/ca-bundle.pem ;; \
        *) cat "$PIP_CERT" >> /pip-config/ca-bundle.pem ;; \
    esac \
 && { echo "[global]"; \
      if [ -s /pip-config/ca-bundle.pem ]; then echo "cert = /etc/pip-build/ca-bundle.pem"; fi; \
      if [ -n "$PIP_INDEX_URL" ]; then echo "index-url = $PIP_INDEX_URL"; fi; \
    } > /pip-config/pip.conf

# ---- build: compile the Cython kernels into a wheel, install it into a virtual environment ----
FROM ${BASE} AS build
# Lets a cache clean-up tell this stage's superseded images from everything else.
LABEL io.frod.stage="build"
ENV PIP_CONFIG_FILE=/etc/pip-build/pip.conf \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    DEBIAN_FRONTEND=noninteractive
# The Python headers come with python:*-slim images but not with Debian's python3.
RUN headers="$(python3 -c 'import sysconfig; print(sysconfig.get_path("include"))')" \
 && extra="" && { [ -f "$headers/Python.h" ] || extra="python3-dev"; } \
 && apt-get update \
 && apt-get install -y --no-install-recommends gcc libc6-dev $extra \
 && rm -rf /var/lib/apt/lists/*
COPY --from=pip-config /pip-config /etc/pip-build
WORKDIR /src
# Build tools (own environment, left behind in this stage) and runtime dependencies are read
# from pyproject.toml alone, so their layers stay cached while only the sources change.
# The tools are installed first: numpy at run time is then never older than the one compiled against.
COPY pyproject.toml ./
RUN python3 -m venv /opt/build-tools \
 && python3 -m venv /opt/frod \
 && python3 -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb')); \
print('\n'.join(p['build-system']['requires']), file=open('/tmp/build-requires.txt', 'w')); \
extras = p['project']['optional-dependencies']; \
print('\n'.join(p['project']['dependencies'] + extras['rq'] + extras['baseline']), \
      file=open('/tmp/runtime-requires.txt', 'w'))" \
 && /opt/build-tools/bin/pip install --upgrade pip \
 && /opt/build-tools/bin/pip install -r /tmp/build-requires.txt \
 && /opt/frod/bin/pip install --upgrade pip \
 && /opt/frod/bin/pip install -r /tmp/runtime-requires.txt
COPY setup.py README.md ./
COPY mesher_core ./mesher_core
COPY service ./service
RUN /opt/build-tools/bin/pip wheel --no-deps --no-build-isolation --wheel-dir /wheels . \
 && /opt/frod/bin/pip install --no-deps /wheels/frod-*.whl \
 && /opt/frod/bin/pip check
# The kernels must import from the installed wheel, not from the source tree.
RUN cd / && /opt/frod/bin/python -c "import mesher_core, service.app; print(mesher_core.__file__)"

# ---- runtime: the virtual environment and tini, no compiler, run as an unprivileged user ----
FROM ${BASE} AS runtime
LABEL org.opencontainers.image.title="frod" \
      org.opencontainers.image.description="FroD 2-D CFD mesh generator and HTTP meshing service"
ENV PATH=/opt/frod/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    FROD_DATA_DIR=/var/lib/frod
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends tini \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 frod \
 && useradd --system --uid 10001 --gid frod --home-dir /var/lib/frod --shell /usr/sbin/nologin frod \
 && mkdir -p /var/lib/frod \
 && chown frod:frod /var/lib/frod
COPY --from=build /opt/frod /opt/frod
USER frod
WORKDIR /var/lib/frod
VOLUME ["/var/lib/frod"]
EXPOSE 8000
# Ready means the job store (or Redis) answers; the image has no curl, Python does the probe.
# FROD_HEALTH_URL lets a container that serves on another port (host networking) keep the check.
# (A `frod worker` container serves no HTTP: give it its own check, as compose.yaml does.)
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, sys, urllib.request; url = os.environ.get('FROD_HEALTH_URL', 'http://127.0.0.1:8000/readyz'); sys.exit(0 if urllib.request.urlopen(url, timeout=4).status == 200 else 1)"]
# tini is PID 1: it reaps the job processes and forwards SIGTERM, so a stop returns running jobs
# to the queue. `-s` keeps it a subreaper when a runtime's own init (`--init`) is PID 1 instead;
# `-e 143` reports the server's clean exit on SIGTERM (uvicorn re-raises the signal) as 0.
ENTRYPOINT ["tini", "-s", "-e", "143", "--", "frod"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
