#!/usr/bin/env bash
# Container tests: build the image, run it, and check it from outside —
#   api_tests pass against it (server_control tests deselected), it runs as a non-root user, it bakes
#   the `three` preset's KTX2 cube (Node.js and the encoder are in the image),
#   /readyz reports a GL renderer, moderngl opens an EGL 4.3 context as that user, and
#   `docker stop` lets an in-flight render finish with 200 before the container exits.
# Prints the image size and build time. Always removes the containers, volumes and images it made;
# a Docker engine it started itself is stopped by its PID and the host's network is left as found
# (that engine runs with --iptables=false --ip-forward=false, builds use the host network, and the
# docker0 bridge and data-root mount it leaves are removed; the script fails if iptables,
# forwarding sysctls, links or mounts differ from before).
# Where no engine can be used or started it prints one line and exits 0.
#
# Environment: PYTHON (runs pytest; default .venv/bin/python), PROBE_DOCKER_CACHE (default
# /var/cache/probe-render: base rootfs tarball, and the data root of an engine started here, which
# keeps the base image and up to 2 GB of build cache between runs), CA_BUNDLE (pip's CA bundle
# for the build).
set -euo pipefail
cd "$(dirname "$0")/.."

readonly DOCKER=/usr/bin/docker
readonly CACHE_DIR=${PROBE_DOCKER_CACHE:-/var/cache/probe-render}
readonly CA_BUNDLE=${CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}
PYTHON=${PYTHON:-.venv/bin/python}
[ -x "$PYTHON" ] || PYTHON=python3
readonly PYTHON
readonly RUN_ID=probe-render-test-$$
readonly IMAGE=probe-render:test-$$
readonly RUN_DIR=/run/$RUN_ID
export DOCKER_BUILDKIT=1

dockerd_pid=
host_before=

skip() { echo "container tests skipped: $*"; exit 0; }
log() { echo "[container] $*"; }

# iptables rules, forwarding sysctls, link names and mounts under the cache: what an engine started
# here must leave as found.
host_state() {
  { iptables-save 2>/dev/null | grep -v '^#' | sed 's/ \[[0-9]*:[0-9]*\]$//' || true
    cat /proc/sys/net/ipv4/ip_forward /proc/sys/net/bridge/bridge-nf-call-iptables 2>/dev/null || true
    ip -o link show 2>/dev/null | awk -F': ' '{print $2}' | sort || true
    grep -F " $CACHE_DIR/" /proc/self/mounts || true
  }
}

cleanup() {
  local status=$?
  set +e
  if "$DOCKER" info >/dev/null 2>&1; then
    "$DOCKER" ps -aq --filter "label=$RUN_ID" | xargs -r "$DOCKER" rm -f -v >/dev/null
    "$DOCKER" network ls -q --filter "label=$RUN_ID" | xargs -r "$DOCKER" network rm >/dev/null
    "$DOCKER" image rm -f "$IMAGE" >/dev/null 2>&1
  fi
  if [ -n "$dockerd_pid" ]; then
    # The data root is this script's cache: keep the newest build cache, at most 2 GB of it.
    "$DOCKER" builder prune -f --keep-storage 2GB >/dev/null 2>&1
    kill "$dockerd_pid" 2>/dev/null
    for _ in $(seq 60); do kill -0 "$dockerd_pid" 2>/dev/null || break; sleep 0.5; done
    kill -0 "$dockerd_pid" 2>/dev/null && kill -9 "$dockerd_pid"
    # dockerd makes its data root a private bind mount of itself and leaves it behind.
    mountpoint -q "$CACHE_DIR/docker" && umount "$CACHE_DIR/docker"
    ip link delete docker0 2>/dev/null
    # Only there if the engine ignored --iptables=false (a daemon.json of its own, say); listing
    # or changing chains when there are none would create an empty table that was not there before.
    if iptables-save 2>/dev/null | grep -q DOCKER; then
      for table in filter nat; do
        iptables -t "$table" -S | grep '^-A' | grep -e '-j DOCKER' -e 'docker0' \
          | sed 's/^-A/-D/' | while read -r rule; do eval "iptables -t $table $rule"; done
        for chain in DOCKER DOCKER-ISOLATION-STAGE-1 DOCKER-ISOLATION-STAGE-2 DOCKER-USER; do
          iptables -t "$table" -F "$chain" 2>/dev/null && iptables -t "$table" -X "$chain"
        done
      done
      iptables -P FORWARD ACCEPT
    fi
    rm -rf "$RUN_DIR"
    if [ "$(host_state)" != "$host_before" ]; then
      echo "[container] host settings differ from before the engine started:" >&2
      diff <(echo "$host_before") <(host_state) >&2
      status=1
    else
      log "engine stopped; iptables, forwarding sysctls, links and mounts are as before"
    fi
  fi
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

install_docker_tools() {
  [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null || return 1
  log "installing docker.io iptables debootstrap"
  apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
    --no-install-recommends docker.io iptables debootstrap >/dev/null
}

start_engine() {
  [ "$(id -u)" = 0 ] || return 1
  mkdir -p "$RUN_DIR" "$CACHE_DIR"
  host_before=$(host_state)
  /usr/sbin/dockerd --data-root "$CACHE_DIR/docker" --exec-root "$RUN_DIR/exec" \
    --pidfile "$RUN_DIR/dockerd.pid" --host "unix://$RUN_DIR/docker.sock" \
    --iptables=false --ip-forward=false >"$RUN_DIR/dockerd.log" 2>&1 &
  dockerd_pid=$!
  export DOCKER_HOST=unix://$RUN_DIR/docker.sock
  for _ in $(seq 60); do
    "$DOCKER" info >/dev/null 2>&1 && return 0
    kill -0 "$dockerd_pid" 2>/dev/null || break
    sleep 0.5
  done
  tail -n 5 "$RUN_DIR/dockerd.log" >&2
  return 1
}

free_port() {
  "$PYTHON" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# --- engine -------------------------------------------------------------------------------------
if [ ! -x "$DOCKER" ] || [ ! -x /usr/sbin/dockerd ] || ! command -v debootstrap >/dev/null; then
  install_docker_tools || [ -x "$DOCKER" ] || skip "no Docker client at $DOCKER and it cannot be installed here"
fi
if "$DOCKER" info >/dev/null 2>&1; then
  log "using the running Docker engine"
else
  start_engine || skip "no Docker engine is running and none can be started here"
  log "started dockerd (pid $dockerd_pid, data root $CACHE_DIR/docker)"
fi

# --- image --------------------------------------------------------------------------------------
env DOCKER="$DOCKER" PROBE_DOCKER_CACHE="$CACHE_DIR" docker/build_base_image.sh
build_secret=()
[ -s "$CA_BUNDLE" ] && build_secret=(--secret "id=ca,src=$CA_BUNDLE")
build_start=$SECONDS
"$DOCKER" build --quiet --network host "${build_secret[@]}" --target runtime -t "$IMAGE" . >/dev/null
log "image built in $((SECONDS - build_start)) s, size $("$DOCKER" image inspect -f '{{.Size}}' "$IMAGE" \
  | awk '{printf "%.0f MB", $1 / 1e6}')"

# --- service ------------------------------------------------------------------------------------
port=$(free_port)
export API_URL=http://127.0.0.1:$port
# The settings api_tests/conftest.py gives its own session server (SESSION_SETTINGS).
container=$("$DOCKER" run -d --label "$RUN_ID" --publish "127.0.0.1:$port:8000" \
  --health-interval 2s --health-start-period 120s \
  -e PROBE_WORKERS=1 -e PROBE_QUEUE_SIZE=16 -e PROBE_DEADLINE_S=120 -e PROBE_MAX_UPLOAD_BYTES=4194304 \
  "$IMAGE" 2> >(grep -v 'IPv4 forwarding is disabled' >&2))
started=$SECONDS
until [ "$("$DOCKER" inspect -f '{{.State.Health.Status}}' "$container")" = healthy ]; do
  if [ "$("$DOCKER" inspect -f '{{.State.Running}}' "$container")" != true ] || ((SECONDS - started > 120)); then
    "$DOCKER" logs "$container" 2>&1 | grep -v '"service.access"' | tail -n 20 >&2
    "$DOCKER" inspect -f '{{with .State.Health}}{{range .Log}}{{.Output}}{{end}}{{end}}' "$container" | tail -n 3 >&2
    echo "[container] the service did not become healthy" >&2
    exit 1
  fi
  sleep 1
done
log "healthy after $((SECONDS - started)) s at $API_URL"

# Every process of the container (tini, the server, its render workers), by numeric uid.
uids=$("$DOCKER" top "$container" -o pid,uid | awk 'NR > 1 {print $2}' | sort -u | tr '\n' ' ')
case " $uids" in *" 0 "* | " ") echo "[container] a process runs as root (uids: $uids)" >&2; exit 1 ;; esac
log "all processes run as uid $uids"

"$PYTHON" - "$API_URL" <<'EOF'
import json, sys, urllib.request
ready = json.load(urllib.request.urlopen(sys.argv[1] + "/readyz", timeout=10))
renderer = ready.get("gl_renderer") or ""
assert renderer, f"/readyz names no GL renderer: {ready}"
print(f"[container] /readyz: GL_RENDERER {renderer!r}")
EOF
"$DOCKER" exec "$container" python -c "import moderngl; ctx = moderngl.create_context(standalone=True, backend='egl', require=430); print('[container] moderngl as', __import__('os').getuid(), 'on', ctx.info['GL_RENDERER'])"
# The image bakes the `three` preset's KTX2 cube: Node.js and the encoder's npm packages are in it.
"$PYTHON" - "$API_URL" <<'EOF'
import json, sys, urllib.request
body = json.dumps({"scene": "cubemap_markers", "position": [0, 1, 0], "size": 16, "mips": True, "preset": "three"})
request = urllib.request.Request(sys.argv[1] + "/v1/bakes", body.encode(), {"Content-Type": "application/json"})
manifest = json.load(urllib.request.urlopen(request, timeout=120))
assert "three_cube.ktx2" in manifest["files"], manifest["files"]
print(f"[container] a three bake with mips writes three_cube.ktx2 ({len(manifest['mips'])} levels)")
EOF

# A failure here is reported at the end, after the stop check has run too.
api_tests_status=0
"$PYTHON" -m pytest -q -p no:cacheprovider api_tests -m "not server_control" || api_tests_status=$?

# --- graceful stop: a render in flight when `docker stop` is sent still answers 200 ---------------
"$PYTHON" - "$API_URL" "$DOCKER" "$container" <<'EOF'
import json, subprocess, sys, threading, time, urllib.request
api_url, docker, container = sys.argv[1:]
body = json.dumps({"scene": "reflections_showcase", "format": "png",
                   "width": 1920, "height": 1080, "bounces": 4, "probe_size": 512}).encode()
outcome = {}

def render():
    request = urllib.request.Request(api_url + "/v1/render", body, {"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=120) as response:
        outcome.update(status=response.status, size=len(response.read()), done=time.monotonic())

thread = threading.Thread(target=render)
thread.start()
time.sleep(1.0)  # the request is queued or rendering by now
stop_sent = time.monotonic()
subprocess.run([docker, "stop", "--time", "120", container], check=True, capture_output=True)
thread.join()
exit_code = subprocess.run([docker, "inspect", "-f", "{{.State.ExitCode}}", container],
                           check=True, capture_output=True, text=True).stdout.strip()
assert outcome.get("status") == 200 and outcome["size"] > 0, f"in-flight render lost: {outcome}"
assert outcome["done"] > stop_sent, "the render finished before docker stop was sent: make it heavier"
# 143: the server re-raises the SIGTERM it drained on (uvicorn does); 137 would be SIGKILL after the timeout.
assert exit_code in ("0", "143"), f"container exited with {exit_code}"
print(f"[container] docker stop: in-flight render answered 200 ({outcome['size']} bytes) "
      f"{outcome['done'] - stop_sent:.1f} s after stop was sent; exit code {exit_code}")
EOF
if [ "$api_tests_status" != 0 ]; then
  echo "[container] api_tests failed against the container" >&2
  exit "$api_tests_status"
fi
log "all container checks passed"
