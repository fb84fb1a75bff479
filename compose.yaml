# docker compose up --build                       the service on http://127.0.0.1:8000
# docker compose --profile test run --rm api-tests  api_tests against it, by service name
# On a GPU host add `gpus: all` under `service` (Compose ≥ 2.30) or a device reservation.
# export RAY_AUTH_TOKEN=$(python3 -c "import secrets; print(secrets.token_hex(32))")
# EXTRAS=ray PROBE_JOBS_EXECUTOR=ray RAY_ADDRESS=ray-head:6379 docker compose --profile ray up --build
#   batch jobs on a Ray head and two Ray workers (one render actor each; `gpus: all` on GPU hosts),
#   every node and the service with the cluster's token (Ray's token authentication)
name: probe-render

services:
  service:
    build:
      context: .
      target: runtime
      secrets: [ca]
      args:
        EXTRAS: ${EXTRAS:-}
    image: probe-render:latest
    ports:
      - "127.0.0.1:8000:8000"
    environment:
      PROBE_WORKERS: "1"
      PROBE_JOBS_EXECUTOR: ${PROBE_JOBS_EXECUTOR:-local}
      RAY_ADDRESS: ${RAY_ADDRESS:-}
      RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:-}
    volumes:
      - probe-data:/data
    # Health: the image's HEALTHCHECK (GET /readyz every 15 s); api-tests waits for it.
    # SIGTERM lets in-flight renders finish; give them time before SIGKILL.
    stop_grace_period: 2m
    restart: unless-stopped

  api-tests:
    profiles: [test]
    build:
      context: .
      target: api-tests
      secrets: [ca]
    image: probe-render:api-tests
    environment:
      API_URL: http://service:8000
    depends_on:
      service:
        condition: service_healthy

  ray-head:
    profiles: [ray]
    build:
      context: .
      target: runtime
      secrets: [ca]
      args:
        EXTRAS: ray
    image: probe-render:ray
    command: ["ray", "start", "--head", "--port=6379", "--num-cpus=0", "--object-store-memory=200000000",
              "--include-dashboard=false", "--disable-usage-stats", "--block"]
    environment:
      RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:-}
    shm_size: 256m

  ray-worker:
    profiles: [ray]
    image: probe-render:ray
    command: ["ray", "start", "--address=ray-head:6379", "--num-cpus=1", "--object-store-memory=200000000",
              "--disable-usage-stats", "--block"]
    environment:
      RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:-}
    depends_on: [ray-head]
    deploy:
      replicas: 2
    shm_size: 256m

volumes:
  probe-data:

# The CA bundle pip trusts during the build: needed where HTTPS is re-signed, harmless elsewhere.
# CA_BUNDLE=PATH where the host keeps it somewhere else.
secrets:
  ca:
    file: ${CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}
