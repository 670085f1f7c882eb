# Distributed deployment on one Docker host: the coordinator owns the object and job stores
# (volume "data") and serves them to the workers over its internal StorageService; every
# internal RPC carries the shared token from the "internal_token" secret.
#   printf '%s' "$(openssl rand -hex 24)" > internal_token
#   docker compose -f docker/compose.yaml up --build
services:
  coordinator:
    build: {context: .., dockerfile: docker/Dockerfile}
    command: >-
      --mode=coordinator --listen=0.0.0.0:50051
      --peers=ingestion=ingestion:50052,training=training:50053,appearance=appearance:50054,motion=motion:50055
      --internal_token_file=/run/secrets/internal_token
    ports: ["50051:50051"]
    volumes: ["data:/data"]
    secrets: [internal_token]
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
secrets:
  internal_token:
    file: ../internal_token
