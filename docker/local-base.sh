#!/usr/bin/env bash
# Builds a Debian bookworm base image from Debian packages alone, for Docker engines that
# cannot pull images: debootstrap's minimal variant, trimmed of what a runtime never reads,
# imported with `docker import`. The images then build on it with
# `--build-arg BASE=clothfit-base:bookworm`.
#
#   docker/local-base.sh [IMAGE]      # default clothfit-base:bookworm
#
# Does nothing when IMAGE exists (CLOTHFIT_BASE_REBUILD=1 builds it again). Needs root, or
# sudo, for debootstrap. DEBIAN_MIRROR picks the mirror (default http://deb.debian.org/debian).
set -euo pipefail

image="${1:-clothfit-base:bookworm}"
suite="bookworm"
mirror="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"

if [ -z "${CLOTHFIT_BASE_REBUILD:-}" ] && docker image inspect "$image" >/dev/null 2>&1; then
    echo "local-base: $image exists"
    exit 0
fi

sudo=()
if [ "$(id -u)" -ne 0 ]; then sudo=(sudo); fi

if ! command -v debootstrap >/dev/null 2>&1; then
    echo "local-base: installing debootstrap" >&2
    "${sudo[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq debootstrap >/dev/null
fi

root="$(mktemp -d "${TMPDIR:-/tmp}/clothfit-base.XXXXXX")"
cleanup() { "${sudo[@]}" rm -rf "$root"; }
trap cleanup EXIT

started=$SECONDS
echo "local-base: debootstrap --variant=minbase $suite from $mirror" >&2
# minbase is essential packages and apt: glibc, libgcc-s1 and passwd (useradd) are all the
# binaries and the Dockerfiles need. Nothing is added.
"${sudo[@]}" debootstrap --variant=minbase "$suite" "$root" "$mirror" >"$root.log" 2>&1 || {
    tail -n 30 "$root.log" >&2
    rm -f "$root.log"
    echo "local-base: debootstrap failed" >&2
    exit 1
}
rm -f "$root.log"

# What a container never reads: package caches and lists, documentation, translations, logs.
# The same trimming debian:bookworm-slim does, so apt-get works again after `apt-get update`.
"${sudo[@]}" chroot "$root" apt-get clean
"${sudo[@]}" rm -rf \
    "$root"/var/lib/apt/lists/* \
    "$root"/var/cache/apt/*.bin \
    "$root"/var/log/* \
    "$root"/usr/share/doc/* \
    "$root"/usr/share/man/* \
    "$root"/usr/share/info/* \
    "$root"/usr/share/locale/* \
    "$root"/tmp/* \
    "$root"/dev/* \
    "$root"/proc/* \
    "$root"/sys/*
# Keep them out of later package installs too, as debian:bookworm-slim does.
"${sudo[@]}" tee "$root/etc/dpkg/dpkg.cfg.d/docker-slim" >/dev/null <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
EOF

# --numeric-owner: the tarball keeps the image's own uids, not the host's names for them.
"${sudo[@]}" tar --numeric-owner -C "$root" -c . |
    docker import \
        --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'CMD ["bash"]' \
        --message "debootstrap --variant=minbase $suite $mirror" \
        - "$image" >/dev/null

size="$(docker image inspect --format '{{.Size}}' "$image")"
echo "local-base: built $image ($((size / 1000000)) MB) in $((SECONDS - started)) s"
