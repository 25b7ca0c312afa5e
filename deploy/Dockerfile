# syntax=docker/dockerfile:1
# Tandem's two images, from one multi-stage build:
#   docker build -f deploy/Dockerfile --target serve   -t tandem-serve .
#   docker build -f deploy/Dockerfile --target trainer -t tandem-trainer .
# The build stage runs the README's own set-up and release build (./dev env,
# then cargo build --release --locked), the commands CI runs.

FROM rust:1.95-bookworm AS build
# The cache (the pinned PyTorch, the build outputs) at a path the trainer
# image keeps: the binaries' rpath to libtorch points into it.
ENV TANDEM_CACHE=/opt/tandem-cache
WORKDIR /src
COPY . .
RUN ./dev env > /tmp/dev-env.sh \
    && . /tmp/dev-env.sh \
    && cargo build --release --locked -p tandem-serve -p tandem \
    && install -D -m 0755 "$CARGO_TARGET_DIR/release/tandem-serve" /out/tandem-serve \
    && install -D -m 0755 "$CARGO_TARGET_DIR/release/tandem" /out/tandem

# The serving image: orchestrator, agent, encoder, gateway. No libtorch.
FROM debian:bookworm-slim AS serve
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/tandem --create-home tandem
COPY --from=build /out/tandem-serve /usr/local/bin/tandem-serve
USER 10001
WORKDIR /var/lib/tandem
EXPOSE 50051 8080 9090
# The command picks the service: `orchestrator`, `agent`, `encoder`, `gateway`.
ENTRYPOINT ["/usr/local/bin/tandem-serve"]
CMD ["--help"]

# The trainer image: the trainer and its registry, with libtorch.
FROM debian:bookworm-slim AS trainer
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates fonts-dejavu-core \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/tandem --create-home tandem
# The pinned PyTorch's venv, at the path the binary's rpath names (its
# libtorch and the CUDA libraries the wheel brings).
COPY --from=build /opt/tandem-cache/torch-2.13.0 /opt/tandem-cache/torch-2.13.0
COPY --from=build /out/tandem /usr/local/bin/tandem
USER 10001
WORKDIR /var/lib/tandem
EXPOSE 50053 9090
ENTRYPOINT ["/usr/local/bin/tandem"]
CMD ["trainer", "--listen", "0.0.0.0:50053", "--registry-dir", "/var/lib/tandem/registry"]
