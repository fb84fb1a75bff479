#!/usr/bin/env bash
# Makes debian:bookworm-slim available to the local Docker engine.
#
# Order: already present → `docker pull` → built here with debootstrap and `docker import`.
# The debootstrapped root filesystem is kept as a tarball under $PROBE_DOCKER_CACHE
# (default /var/cache/probe-render) so that a rerun only imports it (seconds, not a minute).
#
# Environment: DOCKER (client, default /usr/bin/docker), PROBE_DOCKER_CACHE,
# DEBIAN_MIRROR (default http://deb.debian.org/debian).
set -euo pipefail

readonly IMAGE=debian:bookworm-slim
readonly DOCKER=${DOCKER:-/usr/bin/docker}
readonly CACHE_DIR=${PROBE_DOCKER_CACHE:-/var/cache/probe-render}
readonly MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
readonly TARBALL=$CACHE_DIR/bookworm-minbase.tar

if "$DOCKER" image inspect "$IMAGE" >/dev/null 2>&1; then
  exit 0
fi
if timeout 60 "$DOCKER" pull --quiet "$IMAGE" >/dev/null 2>&1; then
  echo "pulled $IMAGE"
  exit 0
fi

if [ ! -s "$TARBALL" ]; then
  command -v debootstrap >/dev/null || { echo "cannot pull $IMAGE and debootstrap is not installed" >&2; exit 1; }
  rootfs=$(mktemp -d)
  trap 'rm -rf "$rootfs" "$rootfs.log"' EXIT
  echo "building $IMAGE with debootstrap (about a minute)"
  debootstrap --variant=minbase bookworm "$rootfs" "$MIRROR" >"$rootfs.log" 2>&1 \
    || { tail -n 20 "$rootfs.log" >&2; exit 1; }
  # Trim it the way the official slim image is trimmed: no docs (copyright notices kept), man pages
  # or translations, now or from later apt runs, and no package lists or downloaded .debs.
  cat >"$rootfs/etc/dpkg/dpkg.cfg.d/slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
path-exclude /usr/share/lintian/*
EOF
  cat >"$rootfs/etc/apt/apt.conf.d/docker-clean" <<'EOF'
DPkg::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
APT::Update::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
Dir::Cache::pkgcache "";
Dir::Cache::srcpkgcache "";
EOF
  find "$rootfs/usr/share/doc" -mindepth 1 -not -type d -not -name copyright -delete
  rm -rf "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/* "$rootfs"/usr/share/locale/* \
         "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
  mkdir -p "$CACHE_DIR"
  tar --numeric-owner -C "$rootfs" -cf "$TARBALL.partial" .
  mv "$TARBALL.partial" "$TARBALL"
fi

"$DOCKER" import --change 'CMD ["bash"]' "$TARBALL" "$IMAGE" >/dev/null
echo "imported $IMAGE from $TARBALL"
