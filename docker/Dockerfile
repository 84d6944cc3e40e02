# syntax=docker/dockerfile:1
# FroD meshing service image. Build from the repository root:
#   docker build -f docker/Dockerfile -t frod .
# Run (embedded backend, jobs kept in a volume):
#   docker run --init -p 8000:8000 -v frod-data:/var/lib/frod frod
# Build arguments:
#   BASE      Python base image (default python:3.11-slim-bookworm); any Debian-based CPython >= 3.11
#   PIP_CERT  optional PEM text of an extra CA certificate for pip (a TLS-inspecting proxy):
#             --build-arg PIP_CERT="$(cat corporate-ca.pem)". Used in the build stage only.

ARG BASE=python:3.11-slim-bookworm

# ---- build: compile the Cython kernels and install the package into a virtual environment ----
FROM ${BASE} AS build
ARG PIP_CERT=""
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN apt-get update \
 && apt-get install -y --no-install-recommends gcc g++ libc6-dev \
 && rm -rf /var/lib/apt/lists/*
RUN python -m venv /opt/frod
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY mesher_core ./mesher_core
COPY service ./service
# The optional certificate is written where pip (and the build backend it runs) will trust it.
RUN if [ -n "$PIP_CERT" ]; then \
        printf '%s\n' "$PIP_CERT" > /tmp/pip-cert.pem \
        && cat /etc/ssl/certs/ca-certificates.crt /tmp/pip-cert.pem > /tmp/pip-bundle.pem \
        && export PIP_CERT=/tmp/pip-bundle.pem; \
    else unset PIP_CERT; fi \
 && /opt/frod/bin/pip install --upgrade pip \
 && /opt/frod/bin/pip install '.[rq,baseline]' \
 && rm -f /tmp/pip-cert.pem /tmp/pip-bundle.pem

# ---- runtime: the virtual environment only, run as an unprivileged user ----
FROM ${BASE} AS runtime
LABEL org.opencontainers.image.title="frod" \
      org.opencontainers.image.description="FroD 2-D CFD mesh generator and HTTP meshing service"
ENV PATH=/opt/frod/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    FROD_DATA_DIR=/var/lib/frod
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
# (A `frod worker` container serves no HTTP: give it its own check, as compose.yaml does.)
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status == 200 else 1)"]
# Run with `docker run --init` (compose: `init: true`): a real PID 1 reaps the job processes
# and forwards SIGTERM, so a stop returns running jobs to the queue.
ENTRYPOINT ["frod"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
