# roadtruth on a cluster: PostGIS, an S3-compatible object store (MinIO), the HTTP server and N
# workers, all configured through environment variables (SPEC §9).
#
#   cp .env.example .env      # then change the example credentials in .env
#   docker compose up -d --build
#   docker compose run --rm migrate token create --role admin --name ops
#   open http://localhost:8080
#
# NOT RUN HERE: the machine this was written on has no container engine, so this file has never
# been started. tests/compose.rs checks it against the binary instead: every roadtruth service's
# subcommand, flags and ROADTRUTH_* variables must exist in `roadtruth <subcommand> --help`.
#
# More workers: `docker compose up -d --scale worker=8`, or run `roadtruth work` on other machines
# with the same DATABASE_URL, ROADTRUTH_OBJECT_STORE and AWS_* values.

name: roadtruth

# Shared by every roadtruth service. `<<: *roadtruth` merges it into a service.
x-roadtruth: &roadtruth
  image: roadtruth:latest
  build: .
  restart: unless-stopped
  environment:
    # The password is the one in .env (see .env.example); it must be URL-safe.
    DATABASE_URL: postgres://roadtruth:${POSTGRES_PASSWORD:?copy .env.example to .env}@postgis:5432/roadtruth
    ROADTRUTH_OBJECT_STORE: s3://roadtruth
    # Read by the object store (crates/objects: AmazonS3Builder::from_env).
    AWS_ACCESS_KEY_ID: ${MINIO_ROOT_USER:?copy .env.example to .env}
    AWS_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:?copy .env.example to .env}
    AWS_REGION: us-east-1
    AWS_ENDPOINT_URL: http://minio:9000
    # MinIO is reached over the compose network without TLS.
    AWS_ALLOW_HTTP: "true"
    # Scratch only: the database and the objects live in postgis and minio.
    ROADTRUTH_DATA_DIR: /var/lib/roadtruth
    RUST_LOG: info
  depends_on: &roadtruth-deps
    postgis:
      condition: service_healthy
    minio-init:
      condition: service_completed_successfully

services:
  postgis:
    image: postgis/postgis:15-3.3
    restart: unless-stopped
    environment:
      POSTGRES_USER: roadtruth
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?copy .env.example to .env}
      POSTGRES_DB: roadtruth
    volumes:
      - postgis-data:/var/lib/postgresql/data
    healthcheck:
      # Over TCP: during first-start initialisation the image runs a socket-only server, which
      # must not count as ready.
      test: ["CMD-SHELL", "pg_isready -h 127.0.0.1 -U roadtruth -d roadtruth"]
      interval: 5s
      timeout: 5s
      retries: 30

  minio:
    image: minio/minio
    command: ["server", "/data", "--console-address", ":9001"]
    restart: unless-stopped
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:?copy .env.example to .env}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?copy .env.example to .env}
    volumes:
      - minio-data:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 30

  # One-shot: creates the bucket that ROADTRUTH_OBJECT_STORE names, then exits.
  minio-init:
    image: minio/mc
    depends_on:
      minio:
        condition: service_healthy
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:?copy .env.example to .env}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?copy .env.example to .env}
    entrypoint: ["/bin/sh", "-c"]
    # $$ leaves the variables to the container's shell, so the secrets stay out of the command.
    command:
      - >-
        mc alias set store http://minio:9000 "$$MINIO_ROOT_USER" "$$MINIO_ROOT_PASSWORD" &&
        mc mb --ignore-existing store/roadtruth
    restart: "no"

  # Applies the migrations once; server and workers start after it succeeds.
  migrate:
    <<: *roadtruth
    command: ["migrate"]
    restart: "no"

  server:
    <<: *roadtruth
    command: ["serve", "--listen", "0.0.0.0:8080"]
    ports:
      - "8080:8080"
    depends_on:
      <<: *roadtruth-deps
      migrate:
        condition: service_completed_successfully

  worker:
    <<: *roadtruth
    command: ["work", "--concurrency", "2"]
    deploy:
      replicas: 3
    # On SIGTERM a worker stops its running jobs and gives them back to the queue; the grace
    # period lets a job reach its next stop check first (if killed, it is retried after its lease).
    stop_grace_period: 30s
    depends_on:
      <<: *roadtruth-deps
      migrate:
        condition: service_completed_successfully

volumes:
  postgis-data:
  minio-data:
