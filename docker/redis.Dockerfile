# Redis from Debian's redis-server package, for running docker/compose.yaml where the official
# redis image cannot be pulled (FROD_REDIS_IMAGE). Build from docker/:
#   podman build --network host --build-arg BASE=<debian image> -f redis.Dockerfile -t frod-redis .
ARG BASE=debian:bookworm-slim
FROM ${BASE}
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends redis-server \
 && rm -rf /var/lib/apt/lists/* \
 && mkdir -p /data \
 && chown redis:redis /data
USER redis
WORKDIR /data
VOLUME ["/data"]
EXPOSE 6379
CMD ["redis-server", "--protected-mode", "no"]
