# syntax=docker/dockerfile:1
# d4gr-server with the web client. Three stages, all Debian 12 (bookworm):
#   web      builds web/dist (Vite needs Node >= 20.19; bookworm's own nodejs is 18,
#            so this stage is the official Node image built on bookworm)
#   build    the project's own tools/install-deps.sh (Debian packages only), then
#            the release preset, target d4gr-server only
#   runtime  bookworm-slim with the binary, the domains and web/dist; runs as an
#            unprivileged user; the SQLite database (and the domains, which
#            PUT /v1/domains may change) live on the volume /var/lib/d4gr
#
#   docker build -t d4gr .
#   docker run -d --name d4gr -p 8080:8080 -v d4gr-data:/var/lib/d4gr d4gr
#   docker logs d4gr          # the first start prints an admin token, once
# tests/docker/check.sh checks this file statically (no Docker engine in CI).

FROM node:20-bookworm-slim AS web
WORKDIR /src/web
COPY web/package.json web/package-lock.json ./
RUN npm ci --no-audit --no-fund --loglevel=error
COPY web/ ./
COPY domains/scenarios/ /src/domains/scenarios/
RUN node node_modules/vite/bin/vite.js build --logLevel warn

FROM debian:bookworm-slim AS build
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
WORKDIR /src
COPY tools/install-deps.sh tools/install-deps.sh
RUN ./tools/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY CMakeLists.txt CMakePresets.json ./
COPY engine/ engine/
COPY api/ api/
COPY storage/ storage/
COPY server/ server/
COPY tools/ tools/
COPY tests/ tests/
COPY bench/ bench/
COPY domains/ domains/
RUN cmake --preset release -DD4GR_BUILD_BENCH=OFF \
 && cmake --build build/release --target d4gr-server \
 && install -D -m 0755 -s build/release/server/d4gr-server /out/d4gr-server

FROM debian:bookworm-slim AS runtime
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
# libsqlite3-0, libpq5: the store (SQLite or PostgreSQL); curl: the health check. Everything else the binary
# links (libstdc++6, libgcc-s1, libc6) is in the base image.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libsqlite3-0 libpq5 curl ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --system --gid 10001 d4gr \
 && useradd --system --uid 10001 --gid 10001 --home-dir /var/lib/d4gr --no-create-home --shell /usr/sbin/nologin d4gr \
 && install -d -o 10001 -g 10001 -m 0750 /var/lib/d4gr
COPY --from=build /out/d4gr-server /usr/local/bin/d4gr-server
COPY --from=build /src/domains/*.json /usr/share/d4gr/domains/
COPY --from=web /src/web/dist/ /usr/share/d4gr/web/
COPY deploy/docker-entrypoint.sh /usr/local/bin/d4gr-entrypoint
ENV D4GR_BIND=0.0.0.0 \
    D4GR_PORT=8080 \
    D4GR_DB=/var/lib/d4gr/d4gr.db \
    D4GR_DOMAINS=/var/lib/d4gr/domains \
    D4GR_WEB=/usr/share/d4gr/web \
    D4GR_SHUTDOWN_TIMEOUT=10
VOLUME ["/var/lib/d4gr"]
WORKDIR /var/lib/d4gr
USER 10001:10001
EXPOSE 8080
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=15s --timeout=3s --start-period=30s --retries=3 \
  CMD curl -fsS -o /dev/null "http://127.0.0.1:${D4GR_PORT}/readyz" || exit 1
ENTRYPOINT ["/usr/local/bin/d4gr-entrypoint"]
CMD ["serve"]
