# riccati-pnt service image.
#
#   docker build -t riccati-pnt .
#   docker run --rm -p 8080:8080 riccati-pnt          # then http://127.0.0.1:8080/
#
# Stage 1 builds the release binary with the same toolchain as CI (rustc 1.95, edition 2024)
# from the locked dependency set, in two layers: the dependencies alone (against stub sources,
# cached until Cargo.toml or Cargo.lock change), then the crate. The binary is stripped.
# Stage 2 is a slim runtime with only the binary, run as an unprivileged user, with a health
# check by the binary itself (`riccati-pnt health`: GET /healthz, no curl needed). Every flag
# of `serve` is also an environment variable (RICCATI_PNT_ADDR, RICCATI_PNT_CORS_ORIGIN, …).

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# No debug info, symbols stripped: the image carries the binary only.
ENV CARGO_PROFILE_RELEASE_DEBUG=0 CARGO_PROFILE_RELEASE_STRIP=symbols
# Dependencies: the manifest names every target, so each gets a stub.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches tests/integration \
    && echo 'fn main() {}' > src/main.rs \
    && touch src/lib.rs tests/integration/main.rs \
    && for bench in observer_epoch rinex_file server_load rtcm_decode; do echo 'fn main() {}' > "benches/$bench.rs"; done \
    && cargo build --release --locked --bin riccati-pnt \
    && rm -rf src benches tests
# The crate (the build context excludes target/ and .git, see .dockerignore). The stubs' build
# is newer than the copied sources: touch the roots so cargo rebuilds the crate.
COPY . .
RUN touch src/main.rs src/lib.rs \
    && cargo build --release --locked --bin riccati-pnt \
    && test -x target/release/riccati-pnt

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --no-create-home riccati \
    && mkdir -p /var/lib/riccati-pnt && chown riccati /var/lib/riccati-pnt
COPY --from=build /src/target/release/riccati-pnt /usr/local/bin/riccati-pnt
USER riccati
# Sessions are kept in the data directory (SQLite): a volume, so they outlive the container.
ENV RICCATI_PNT_ADDR=0.0.0.0:8080 RICCATI_PNT_LOG_FORMAT=json RICCATI_PNT_DATA_DIR=/var/lib/riccati-pnt
VOLUME /var/lib/riccati-pnt
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=5s --retries=3 CMD ["riccati-pnt", "health"]
ENTRYPOINT ["riccati-pnt"]
CMD ["serve"]
