# docker compose up --build                       the service on http://127.0.0.1:8000
# docker compose --profile test run --rm api-tests  api_tests against it, by service name
# On a GPU host add `gpus: all` under `service` (Compose ≥ 2.30) or a device reservation.
name: probe-render

services:
  service:
    build:
      context: .
      target: runtime
      secrets: [ca]
    image: probe-render:latest
    ports:
      - "127.0.0.1:8000:8000"
    environment:
      PROBE_WORKERS: "1"
    volumes:
      - probe-data:/data
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status != 200)"]
      interval: 15s
      timeout: 5s
      start_period: 120s
      retries: 3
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

volumes:
  probe-data:

# The host's CA bundle, for pip during the build (needed where HTTPS is re-signed; harmless elsewhere).
secrets:
  ca:
    file: /etc/ssl/certs/ca-certificates.crt
