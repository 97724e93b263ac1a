# The catalogue on PostgreSQL with Celery workers on Redis: `docker compose up`.
# API on http://localhost:8000 (OpenAPI at /docs). Create a key with:
#   docker compose run --rm api fragcat apikey create --name me
# Scale out the short trajectory batches (and, separately, the long aero/CFD jobs):
#   docker compose up --scale worker-trajectories=8 --scale worker-aero=2
# The API only enqueues (FRAGCAT_JOB_RUNNER=celery); workers read the same settings from their own
# environment; every process shares the blob volume (across machines: a shared file system or s3://).

x-fragcat-env: &fragcat-env
  FRAGCAT_PRODUCTION: "true"
  FRAGCAT_DATABASE_URL: postgresql+psycopg://fragcat:${POSTGRES_PASSWORD:-fragcat-dev-password}@postgres:5432/fragcat
  FRAGCAT_BLOB_DIR: /data/blobs
  FRAGCAT_BROKER_URL: redis://redis:6379/0
  FRAGCAT_JOB_RUNNER: celery
  FRAGCAT_JOB_LEASE_S: "30"
  FRAGCAT_REQUIRE_API_KEY_FOR_READS: "false"

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: fragcat
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-fragcat-dev-password}
      POSTGRES_DB: fragcat
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U fragcat -d fragcat"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  redis:
    image: redis:7
    # The broker must not lose or evict messages: append-only file, no eviction.
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec",
              "--maxmemory-policy", "noeviction"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  migrate:
    build: .
    command: ["fragcat", "db", "upgrade"]
    environment: *fragcat-env
    depends_on:
      postgres:
        condition: service_healthy
    restart: "no"

  api:
    build: .
    command: ["fragcat", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment: *fragcat-env
    ports:
      - "8000:8000"
    volumes:
      - blobs:/data/blobs
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health')"]
      interval: 10s
      timeout: 5s
      retries: 6
    restart: unless-stopped

  worker-trajectories:
    build: .
    command: ["fragcat", "worker", "--queues", "trajectories"]
    environment: *fragcat-env
    volumes:
      - blobs:/data/blobs
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    # SIGTERM is a warm shutdown: the running batch (seconds) finishes and is acknowledged
    stop_grace_period: 2m
    restart: unless-stopped

  worker-aero:
    build: .
    command: ["fragcat", "worker", "--queues", "aero"]
    environment: *fragcat-env
    volumes:
      - blobs:/data/blobs
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    # coefficient-table chunks and flow-solver orientations run for minutes: let them finish
    stop_grace_period: 15m
    restart: unless-stopped

  beat:
    build: .
    # the periodic reaper; safe to run beside the API's own sweep (a PostgreSQL advisory lock)
    command: ["fragcat", "beat"]
    environment: *fragcat-env
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    restart: unless-stopped

volumes:
  pgdata:
  redisdata:
  blobs:
