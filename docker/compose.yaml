# Distributed deployment on one Docker host: job records in PostgreSQL (service
# "postgres"); the coordinator owns the object store (volume "data") and serves it to the
# workers over its internal StorageService; every internal RPC carries the shared token from
# the "internal_token" secret. The database password is in two secrets: the server's
# (pg_password) and libpq's .pgpass line for the coordinator (pgpass).
#   printf '%s' "$(openssl rand -hex 24)" > internal_token
#   pw="$(openssl rand -hex 24)"; printf '%s' "$pw" > pg_password
#   printf 'postgres:5432:avatar:avatar:%s\n' "$pw" > pgpass; chmod 600 pgpass
#   docker compose -f docker/compose.yaml up --build
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: avatar
      POSTGRES_DB: avatar
      POSTGRES_PASSWORD_FILE: /run/secrets/pg_password
    volumes: ["jobs:/var/lib/postgresql/data"]
    secrets: [pg_password]
    healthcheck: {test: ["CMD", "pg_isready", "-U", "avatar"], interval: 2s, retries: 30}
  coordinator:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: >-
      --mode=coordinator --listen=0.0.0.0:50051
      --job_store=postgresql://avatar@postgres:5432/avatar
      --peers=ingestion=ingestion:50052,training=training:50053,appearance=appearance:50054,motion=motion:50055
      --internal_token_file=/run/secrets/internal_token
    environment: {PGPASSFILE: /run/secrets/pgpass}
    depends_on: {postgres: {condition: service_healthy}}
    ports: ["50051:50051"]
    volumes: ["data:/data"]
    secrets: [internal_token, pgpass]
  ingestion:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: --mode=ingestion --listen=0.0.0.0:50052 --storage=coordinator:50051 --internal_token_file=/run/secrets/internal_token
    secrets: [internal_token]
  training:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: --mode=training --listen=0.0.0.0:50053 --storage=coordinator:50051 --internal_token_file=/run/secrets/internal_token
    secrets: [internal_token]
  appearance:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: --mode=appearance --listen=0.0.0.0:50054 --storage=coordinator:50051 --internal_token_file=/run/secrets/internal_token
    secrets: [internal_token]
  motion:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: --mode=motion --listen=0.0.0.0:50055 --storage=coordinator:50051 --internal_token_file=/run/secrets/internal_token
    secrets: [internal_token]
volumes:
  data: {}
  jobs: {}
secrets:
  internal_token:
    file: ../internal_token
  pg_password:
    file: ../pg_password
  pgpass:
    file: ../pgpass
