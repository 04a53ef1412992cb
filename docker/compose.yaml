# tetflow-server with its job store on a named volume and a bearer-token file.
#
#   install -d -m 0700 docker/secrets
#   (umask 022; openssl rand -hex 24 > docker/secrets/tokens)   # one line per client: TOKEN [TENANT]
#   docker compose -f docker/compose.yaml up -d --build
#   docker compose -f docker/compose.yaml ps                     # STATUS shows (healthy)
#
# The port is published on the host's loopback only; clients on the host use 127.0.0.1:50051
# with the token (docker/README.md shows the Python and the C++ client). To serve other hosts,
# change the address below, and put TLS in front or start the server with --tls_cert/--tls_key.
# Podman: `podman-compose -f docker/compose.yaml up -d` works the same way.
name: tetflow

services:
  server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE: ${TETFLOW_BASE:-debian:bookworm-slim}   # any Debian 12 image
    image: ${TETFLOW_IMAGE:-tetflow:latest}
    init: true                       # PID 1 forwards SIGTERM and reaps; the server drains on it
    command: ["--tokens=/run/secrets/tetflow_tokens"]   # appended to the image's ENTRYPOINT
    ports:
      - "127.0.0.1:${TETFLOW_PORT:-50051}:50051"   # host loopback only
    volumes:
      - tetflow-data:/var/lib/tetflow
    secrets:
      - tetflow_tokens
    stop_grace_period: 40s           # > the server's --grace (30 s) for running jobs
    restart: unless-stopped
    # healthcheck: the image's HEALTHCHECK (tetflow-healthcheck, grpc.health.v1 on 127.0.0.1:50051)

  # The image's C++ command line against the server, over the compose network; files to submit
  # or fetch go through docker/work (mounted at /work). The token is the first word of the
  # first line of the token file:
  #   docker compose -f docker/compose.yaml run --rm cli example in.mesh
  #   docker compose -f docker/compose.yaml run --rm cli improve-remote in.mesh out.mesh
  #   docker compose -f docker/compose.yaml run --rm cli list
  cli:
    image: ${TETFLOW_IMAGE:-tetflow:latest}
    profiles: ["tools"]
    depends_on:
      server:
        condition: service_healthy
    entrypoint:
      - /bin/sh
      - -c
      - 'read -r TETFLOW_TOKEN _ < /run/secrets/tetflow_tokens && export TETFLOW_TOKEN && exec /usr/local/bin/tetflow "$$@"'
      - tetflow
    environment:
      TETFLOW_SERVER: server:50051
    volumes:
      - ./work:/work
    working_dir: /work
    secrets:
      - tetflow_tokens

secrets:
  tetflow_tokens:
    file: ./secrets/tokens           # must be readable by the container's user (uid 10001)

volumes:
  tetflow-data:
