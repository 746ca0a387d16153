# An image with the caustic binary, for the Indexed Jobs of this directory:
#   docker build -f distributed/kubernetes/Dockerfile -t REGISTRY/caustic:TAG .
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p caustic-cli

FROM debian:bookworm-slim
COPY --from=build /src/target/release/caustic /usr/local/bin/caustic
COPY --from=build /src/scenes /scenes
ENTRYPOINT ["/usr/local/bin/caustic"]
