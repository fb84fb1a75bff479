# Probe render service: headless OpenGL through EGL — Mesa llvmpipe on any host, the NVIDIA
# driver through glvnd under `docker run --gpus all`.
#
#   DOCKER_BUILDKIT=1 docker build --secret id=ca,src=/etc/ssl/certs/ca-certificates.crt -t probe-render .
#   docker run -p 8000:8000 -v probe-data:/data probe-render
#
# The `ca` secret is optional: it replaces the CA bundle pip trusts, for networks that re-sign HTTPS.
# Targets: `runtime` (the default, last stage) and `api-tests` (the same plus the [dev] extra;
# runs api_tests against $API_URL). With `--build-arg EXTRAS=ray` the image is also a Ray node
# (RAY_AUTH_TOKEN: the cluster's token, from the host's environment):
#   docker run --gpus all --shm-size 1g -e RAY_AUTH_TOKEN probe-render ray start --address=HEAD:6379 --block
ARG BASE_IMAGE=debian:bookworm-slim

# /opt/venv: exactly uv.lock's runtime packages (and the EXTRAS groups), binary wheels only, then the
# project's wheel, built here by the locked setuptools. Only the lock goes in before the packages, so
# source edits never rebuild (or re-copy) that layer.
FROM ${BASE_IMAGE} AS builder
# Unpinned on purpose: the base's Debian release fixes the versions; pins break on every point release.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3 python3-venv ca-certificates \
 && rm -rf /var/lib/apt/lists/*
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt \
    SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    UV_NO_CACHE=1 \
    UV_PYTHON_DOWNLOADS=never \
    UV_PROJECT_ENVIRONMENT=/opt/venv \
    UV_LINK_MODE=copy
WORKDIR /app
COPY requirements-uv.txt ./
RUN --mount=type=secret,id=ca,target=/etc/ssl/certs/ca-certificates.crt \
    python3 -m venv /opt/uv \
 && /opt/uv/bin/pip install --require-hashes -r requirements-uv.txt
COPY pyproject.toml uv.lock ./
# EXTRAS: optional-dependency groups to add, comma-separated (`--build-arg EXTRAS=ray`: a Ray worker image).
# /opt/build holds the locked build backend (the `build` group), kept out of the runtime venv.
ARG EXTRAS=""
RUN --mount=type=secret,id=ca,target=/etc/ssl/certs/ca-certificates.crt \
    /opt/uv/bin/uv sync --frozen --no-install-project --no-default-groups --no-build --python /usr/bin/python3 \
      $(echo "$EXTRAS" | tr ',' '\n' | sed '/^$/d; s/^/--extra /') \
 && UV_PROJECT_ENVIRONMENT=/opt/build /opt/uv/bin/uv sync --frozen --no-install-project --only-group build \
      --python /usr/bin/python3
COPY README.md ./
COPY renderer renderer
COPY service service
RUN /opt/uv/bin/uv build --offline --wheel --no-build-isolation --python /opt/build/bin/python --out-dir /dist . \
 && /opt/uv/bin/uv pip install --offline --python /opt/venv/bin/python --no-deps /dist/*.whl

# The same venv plus the [dev] extra, for the api-tests image.
FROM builder AS test-builder
RUN --mount=type=secret,id=ca,target=/etc/ssl/certs/ca-certificates.crt \
    /opt/uv/bin/uv sync --frozen --no-install-project --no-default-groups --no-build --inexact --extra dev \
      --python /usr/bin/python3

# The KTX2 encoder's npm packages (package-lock.json's dependencies, not the test-only devDependencies):
# renderer/ktx2.py runs them with Node.js for the `three` preset's KTX2 cube.
FROM ${BASE_IMAGE} AS node-deps
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends nodejs npm ca-certificates \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/node
COPY package.json package-lock.json ./
RUN --mount=type=secret,id=ca,target=/etc/ssl/certs/ca-certificates.crt \
    NPM_CONFIG_CAFILE=/etc/ssl/certs/ca-certificates.crt npm ci --omit=dev --no-audit --no-fund

# Python, Node.js (the KTX2 encoder), the EGL/GL runtime (no compilers) and the venv with the installed
# wheel: the shaders, the viewer and the bundled scenes come from inside the package.
FROM ${BASE_IMAGE} AS app
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      python3 tini nodejs \
      libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1 \
 && rm -rf /var/lib/apt/lists/*
# glvnd tries the NVIDIA EGL driver first where the NVIDIA container runtime mounts it, then Mesa.
COPY docker/10_nvidia.json /usr/share/glvnd/egl_vendor.d/10_nvidia.json
# A home directory for Mesa's shader cache (~/.cache/mesa_shader_cache).
RUN useradd --system --user-group --uid 10001 --create-home --home-dir /home/probe \
      --shell /usr/sbin/nologin probe \
 && mkdir /data \
 && chown probe:probe /data
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    EGL_PLATFORM=surfaceless \
    NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility \
    PROBE_DATA_DIR=/data \
    KTX2_NODE_MODULES=/opt/node_modules
COPY --from=builder /opt/venv /opt/venv
COPY --from=node-deps /opt/node/node_modules /opt/node_modules
WORKDIR /app

# `docker run --network NET -e API_URL=http://service:8000 probe-render:api-tests`
FROM app AS api-tests
COPY --from=test-builder /opt/venv /opt/venv
COPY api_tests api_tests
USER 10001:10001
ENTRYPOINT ["tini", "--"]
CMD ["python", "-m", "pytest", "-q", "-p", "no:cacheprovider", "api_tests", "-m", "not server_control"]

FROM app AS runtime
USER 10001:10001
VOLUME ["/data"]
EXPOSE 8000
# Ready = a render worker holds a GL context and has rendered its warm-up frame (any non-200 fails).
HEALTHCHECK --interval=15s --timeout=5s --start-period=120s --retries=3 \
  CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status != 200)"]
# tini as PID 1 forwards SIGTERM to the server, which finishes in-flight requests before it exits.
ENTRYPOINT ["tini", "--"]
CMD ["python", "-m", "service", "--host", "0.0.0.0", "--port", "8000"]
