# tripwattd on Debian 12 (bookworm). Build from the repository root:
#   docker build -f docker/Dockerfile -t tripwatt .
# Until authentication exists tripwattd serves loopback addresses only
# (--no-auth), so run it on the host's network namespace:
#   docker run --rm --network host -v tripwatt-data:/var/lib/tripwatt tripwatt
# and reach it at http://127.0.0.1:8080 from the host.

FROM debian:12-slim AS build
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      gcc make pkg-config libc6-dev \
      libmicrohttpd-dev libcjson-dev libsqlite3-dev libcurl4-openssl-dev libssl-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# `make` builds bin/tripwatt and bin/tripwattd (migrations are embedded)
RUN make clean && make -j"$(nproc)" all

FROM debian:12-slim
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libmicrohttpd12 libcjson1 libsqlite3-0 libcurl4 libssl3 ca-certificates curl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --home-dir /var/lib/tripwatt --create-home --shell /usr/sbin/nologin tripwatt
COPY --from=build /src/bin/tripwattd /src/bin/tripwatt /usr/local/bin/
USER tripwatt
WORKDIR /var/lib/tripwatt
VOLUME ["/var/lib/tripwatt"]
ENV TRIPWATT_LISTEN=127.0.0.1:8080 \
    TRIPWATT_DB=/var/lib/tripwatt/tripwatt.db \
    TRIPWATT_WORKERS=2 \
    TRIPWATT_LOG_LEVEL=info \
    TRIPWATT_NO_AUTH=1
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s CMD curl -fs http://127.0.0.1:8080/healthz || exit 1
# SIGTERM (docker stop) stops tripwattd cleanly within 10 s
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/tripwattd"]
