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
#
# Profile "cluster": PostgreSQL and two servers sharing its job store (one queue; either server
# answers about any job; a server that dies loses nothing: its jobs are re-queued after --lease):
#   (umask 022; openssl rand -hex 24 > docker/secrets/pg_password)
#   docker compose -f docker/compose.yaml --profile cluster up -d --build postgres server-a server-b
#   # clients: 127.0.0.1:50061 (server-a) or 127.0.0.1:50062 (server-b), the same token file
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

  # --- profile "cluster": one PostgreSQL, two stateless servers on it ---
  postgres:
    image: ${TETFLOW_POSTGRES_IMAGE:-postgres:15-bookworm}   # PostgreSQL 15 on Debian 12
    profiles: ["cluster"]
    environment:
      POSTGRES_USER: tetflow
      POSTGRES_DB: tetflow
      POSTGRES_PASSWORD_FILE: /run/secrets/tetflow_pg_password
    volumes:
      - tetflow-pg:/var/lib/postgresql/data
    secrets:
      - tetflow_pg_password
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "tetflow", "-d", "tetflow"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  server-a: &cluster-server
    image: ${TETFLOW_IMAGE:-tetflow:latest}
    profiles: ["cluster"]
    init: true
    depends_on:
      postgres:
        condition: service_healthy
    # The password reaches libpq as PGPASSWORD (read from the secret, never on the command line).
    # The schema is created by the first server that connects.
    entrypoint:
      - /bin/sh
      - -c
      - 'PGPASSWORD=$$(cat /run/secrets/tetflow_pg_password) && export PGPASSWORD && exec /usr/local/bin/tetflow-server --listen=0.0.0.0:50051 "$$@"'
      - tetflow-server
    command: ["--store=postgresql://tetflow@postgres:5432/tetflow", "--lease=10s",
              "--tokens=/run/secrets/tetflow_tokens"]
    ports:
      - "127.0.0.1:${TETFLOW_PORT_A:-50061}:50051"
    secrets:
      - tetflow_tokens
      - tetflow_pg_password
    stop_grace_period: 40s
    restart: unless-stopped

  server-b:
    <<: *cluster-server
    ports:
      - "127.0.0.1:${TETFLOW_PORT_B:-50062}:50051"

secrets:
  tetflow_tokens:
    file: ./secrets/tokens           # must be readable by the container's user (uid 10001)
  tetflow_pg_password:
    file: ./secrets/pg_password      # profile cluster: one line, the database password

volumes:
  tetflow-data:
  tetflow-pg:
