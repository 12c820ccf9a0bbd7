# riccati-pnt service image.
#
#   docker build -t riccati-pnt .
#   docker run --rm -p 8080:8080 riccati-pnt
#
# Stage 1 builds the release binary with the same toolchain as CI (rustc 1.95, edition 2024)
# from the locked dependency set; stage 2 is a slim runtime with only the binary, run as an
# unprivileged user. The service listens on 0.0.0.0:8080 inside the container.

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# The whole package (manifest, lock, sources, benches and tests the manifest names); the
# build context excludes target/ and .git (see .dockerignore).
COPY . .
RUN cargo build --release --locked --bin riccati-pnt

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --no-create-home riccati
COPY --from=build /src/target/release/riccati-pnt /usr/local/bin/riccati-pnt
USER riccati
EXPOSE 8080
ENTRYPOINT ["riccati-pnt"]
CMD ["serve", "--addr", "0.0.0.0:8080"]
