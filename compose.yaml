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

volumes:
  probe-data:

# The CA bundle pip trusts during the build: needed where HTTPS is re-signed, harmless elsewhere.
# CA_BUNDLE=PATH where the host keeps it somewhere else.
secrets:
  ca:
    file: ${CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}
