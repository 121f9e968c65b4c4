#!/usr/bin/env bash
# Build the Docker base image fdrio-base:bookworm from Debian's packages,
# with no image registry: debootstrap a minimal bookworm root file system
# and `docker import` it.
#
# WHY: this machine (and CI) has a Docker engine but cannot pull images, so
# python:3.11-slim is not available. Debian bookworm ships CPython 3.11, the
# same minor version as the host, so the host-built wheelhouse installs into
# it offline. Users with a registry never need this script: the Dockerfile's
# default base is python:3.11-slim.
#
# Packages: python3, python3-venv (the Dockerfile creates /opt/venv),
# ca-certificates. Nothing else: the manylinux wheels of opencv-python-headless,
# pyfftw, eclipse-zenoh, numpy, scipy and matplotlib vendor their shared
# libraries (checked with `import cv2, pyfftw, zenoh` and a matplotlib PNG
# inside this image), so no libgl/libglib is needed. Add any to EXTRA_PACKAGES.
#
# Usage: scripts/build-base-image.sh [--force]
# Env:   FDRIO_BASE_IMAGE (default fdrio-base:bookworm)
#        FDRIO_DEBIAN_MIRROR (default: the Debian mirror apt uses on this host)
set -euo pipefail

IMAGE="${FDRIO_BASE_IMAGE:-fdrio-base:bookworm}"
PACKAGES="python3,python3-venv,ca-certificates"
EXTRA_PACKAGES=""

if [[ "${1:-}" != "--force" ]] && docker image inspect "$IMAGE" > /dev/null 2>&1; then
    echo "build-base-image: $IMAGE already exists (--force to rebuild)"
    exit 0
fi
if ! command -v debootstrap > /dev/null; then
    # A fresh CI machine has apt and root but not debootstrap.
    if [[ "$(id -u)" == 0 ]] && command -v apt-get > /dev/null; then
        echo "build-base-image: installing debootstrap"
        { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap; } > /dev/null
    else
        echo "build-base-image: debootstrap is missing (apt-get install -y debootstrap)" >&2
        exit 1
    fi
fi

# The Debian mirror apt is configured with: a one-line `deb URL bookworm ...`
# entry or a deb822 `URIs:` field (skipping the security archive).
apt_mirror() {
    local files=(/etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources)
    { cat "${files[@]}" 2> /dev/null || true; } \
        | sed -nE 's/^deb +(\[[^]]*\] +)?(https?:[^ ]+) +bookworm( |$).*/\2/p; s/^URIs: *(https?:[^ ]+).*/\1/p' \
        | grep -v -- '-security' | grep -i debian | sed -n 1p || true
}
MIRROR="${FDRIO_DEBIAN_MIRROR:-$(apt_mirror)}"
MIRROR="${MIRROR:-http://deb.debian.org/debian}"

ROOTFS="$(mktemp -d)/rootfs"
trap 'rm -rf "$(dirname "$ROOTFS")"' EXIT
echo "build-base-image: debootstrap bookworm from $MIRROR"
debootstrap --variant=minbase --include="$PACKAGES${EXTRA_PACKAGES:+,$EXTRA_PACKAGES}" \
    bookworm "$ROOTFS" "$MIRROR" > "$(dirname "$ROOTFS")/debootstrap.log" 2>&1 \
    || { tail -n 20 "$(dirname "$ROOTFS")/debootstrap.log" >&2; exit 1; }
# The downloaded .debs are not needed in the image.
rm -rf "$ROOTFS"/var/cache/apt/archives/*.deb "$ROOTFS"/var/lib/apt/lists/*

# docker import gives an image with no config: set what a pulled base has.
tar -C "$ROOTFS" -c . | docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' \
    --change 'CMD ["/bin/bash"]' \
    - "$IMAGE" > /dev/null
echo "build-base-image: $IMAGE ($(docker image inspect --format '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1/1e6}'))"
