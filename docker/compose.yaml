# Distributed deployment on one Docker host, on shared systems: job records and the object
# catalog in PostgreSQL (service "postgres"), object bytes in an S3-compatible bucket (MinIO,
# service "minio"; any S3 works with --s3_endpoint). Every avatard reads and writes the bucket
# itself; every internal RPC carries the shared token from the "internal_token" secret.
# Secrets, made once beside the repository:
#   printf '%s' "$(openssl rand -hex 24)" > internal_token
#   pw="$(openssl rand -hex 24)"; printf '%s' "$pw" > pg_password
#   printf 'postgres:5432:avatar:avatar:%s\n' "$pw" > pgpass; chmod 600 pgpass
#   printf 'AWS_ACCESS_KEY_ID=avatar\nAWS_SECRET_ACCESS_KEY=%s\n' "$(openssl rand -hex 24)" > s3.env
#   docker compose -f docker/compose.yaml up --build
# (the "bucket" service creates the bucket "avatar" before the avatard services start).
x-avatard: &avatard
  build: {context: .., dockerfile: docker/Dockerfile}
  environment: {PGPASSFILE: /run/secrets/pgpass}
  env_file: [../s3.env]
  secrets: [internal_token, pgpass]
  depends_on:
    postgres: {condition: service_healthy}
    bucket: {condition: service_completed_successfully}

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
  minio:
    image: minio/minio
    env_file: [../s3.env]  # its root credentials are the ones avatard signs with
    entrypoint: ["sh", "-c", "MINIO_ROOT_USER=$$AWS_ACCESS_KEY_ID MINIO_ROOT_PASSWORD=$$AWS_SECRET_ACCESS_KEY exec minio server /data"]
    volumes: ["objects:/data"]
  bucket:
    image: minio/mc
    env_file: [../s3.env]
    depends_on: [minio]
    entrypoint: ["sh", "-c", "until mc alias set s3 http://minio:9000 $$AWS_ACCESS_KEY_ID $$AWS_SECRET_ACCESS_KEY; do sleep 1; done; mc mb --ignore-existing s3/avatar"]
  coordinator:
    <<: *avatard
    command:
      - --mode=coordinator
      - --listen=0.0.0.0:50051
      - --peers=ingestion=ingestion:50052,training=training:50053,appearance=appearance:50054,motion=motion:50055
      - --job_store=postgresql://avatar@postgres:5432/avatar
      - --object_store=s3://avatar/objects
      - --s3_endpoint=http://minio:9000
      - --internal_token_file=/run/secrets/internal_token
    ports: ["50051:50051"]
  ingestion:
    <<: *avatard
    command: [--mode=ingestion, --listen=0.0.0.0:50052,
              --job_store=postgresql://avatar@postgres:5432/avatar,
              --object_store=s3://avatar/objects, --s3_endpoint=http://minio:9000,
              --internal_token_file=/run/secrets/internal_token]
  training:
    <<: *avatard
    command: [--mode=training, --listen=0.0.0.0:50053,
              --job_store=postgresql://avatar@postgres:5432/avatar,
              --object_store=s3://avatar/objects, --s3_endpoint=http://minio:9000,
              --internal_token_file=/run/secrets/internal_token]
  appearance:
    <<: *avatard
    command: [--mode=appearance, --listen=0.0.0.0:50054,
              --job_store=postgresql://avatar@postgres:5432/avatar,
              --object_store=s3://avatar/objects, --s3_endpoint=http://minio:9000,
              --internal_token_file=/run/secrets/internal_token]
  motion:
    <<: *avatard
    command: [--mode=motion, --listen=0.0.0.0:50055,
              --job_store=postgresql://avatar@postgres:5432/avatar,
              --object_store=s3://avatar/objects, --s3_endpoint=http://minio:9000,
              --internal_token_file=/run/secrets/internal_token]
volumes:
  jobs: {}
  objects: {}
secrets:
  internal_token:
    file: ../internal_token
  pg_password:
    file: ../pg_password
  pgpass:
    file: ../pgpass
