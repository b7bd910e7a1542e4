# A master and a scalable slave service on one Docker network, TLS between them.
#
#   mkdir -p secrets out
#   head -c 32 /dev/urandom | base64 > secrets/token && chmod 600 secrets/token
#   cargo run --release -p brewster-cli -- tls-cert --out-dir secrets --name master
#   docker compose up --build --scale slave=4
#
# Frames appear in ./out; a restart skips the frames already there.
services:
  master:
    build: .
    image: brewster
    command: ["master", "--listen", "0.0.0.0:7878", "--token-file", "/run/secrets/token", "--tls-cert", "/run/secrets/cert", "--tls-key", "/run/secrets/key", "--min-slaves", "1", "scenes/orbit.rhai", "--out-dir", "/out", "--stats-json", "/out/stats.json"]
    secrets: [token, cert, key]
    volumes:
      - ./out:/out
    expose: ["7878"]
  slave:
    image: brewster
    depends_on: [master]
    command: ["slave", "--connect", "master:7878", "--token-file", "/run/secrets/token", "--tls-ca", "/run/secrets/cert", "--memory-mb", "2048"]
    secrets: [token, cert]
    deploy:
      replicas: 2
secrets:
  token:
    file: ./secrets/token
  cert:
    file: ./secrets/cert.pem
  key:
    file: ./secrets/key.pem
