# The brewster binary in a small image: `docker build -t brewster .`
# Used by docker-compose.yml (master + scalable slaves) and deploy/k8s/.
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p brewster-cli

FROM debian:bookworm-slim
COPY --from=build /src/target/release/brewster /usr/local/bin/brewster
COPY scenes /opt/brewster/scenes
WORKDIR /opt/brewster
ENTRYPOINT ["brewster"]
