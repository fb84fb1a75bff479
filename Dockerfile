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

# /opt/venv with the build requirements and dependencies from pyproject.toml, binary wheels only.
# Only pyproject.toml goes in, so source edits never rebuild (or re-copy) this layer.
FROM ${BASE_IMAGE} AS builder
# Unpinned on purpose: the base's Debian release fixes the versions; pins break on every point release.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3 python3-venv ca-certificates \
 && rm -rf /var/lib/apt/lists/*
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1
RUN python3 -m venv /opt/venv
WORKDIR /app
COPY pyproject.toml ./
# EXTRAS: optional-dependency groups to add, comma-separated (`--build-arg EXTRAS=ray`: a Ray worker image).
ARG EXTRAS=""
RUN --mount=type=secret,id=ca,target=/etc/ssl/certs/ca-certificates.crt \
    python3 -c "import os, tomllib; p = tomllib.load(open('pyproject.toml', 'rb')); extras = [p['project']['optional-dependencies'][e] for e in os.environ['EXTRAS'].split(',') if e]; print(*p['build-system']['requires'], *p['project']['dependencies'], *sum(extras, []), sep='\n')" \
      > /tmp/requirements.txt \
 && /opt/venv/bin/pip install --only-binary=:all: -r /tmp/requirements.txt

# The [dev] extra's packages that the venv lacks, under /opt/dev laid out like the venv (bin/, lib/).
FROM builder AS test-builder
RUN --mount=type=secret,id=ca,target=/etc/ssl/certs/ca-certificates.crt \
    python3 -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['project']['optional-dependencies']['dev'], sep='\n')" \
      > /tmp/dev-requirements.txt \
 && /opt/venv/bin/pip install --only-binary=:all: --prefix /opt/dev -r /tmp/dev-requirements.txt

# Python, the EGL/GL runtime (no compilers) and the project installed editable from /app, so the
# renderer finds shaders/ and scenes/ next to its package exactly as in a checkout.
FROM ${BASE_IMAGE} AS app
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      python3 tini \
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
    PROBE_SCENES_DIR=/app/scenes
COPY --from=builder /opt/venv /opt/venv
WORKDIR /app
COPY . .
# Offline: the build requirements are already in the venv.
RUN pip install --no-cache-dir --disable-pip-version-check --no-deps --no-build-isolation --editable .

# `docker run --network NET -e API_URL=http://service:8000 probe-render:api-tests`
FROM app AS api-tests
COPY --from=test-builder /opt/dev /opt/venv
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
