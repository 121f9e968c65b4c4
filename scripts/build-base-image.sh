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
# Usage: scripts/build-base-image.sh [--force] [MIRROR=URL]
#   MIRROR   the Debian archive to debootstrap from (also read from the
#            environment); default: the one this host's apt sources name
#            (scripts/debian-mirror.sh). No mirror is written into the project.
# Env:   FDRIO_BASE_IMAGE (default fdrio-base:bookworm)
set -euo pipefail

IMAGE="${FDRIO_BASE_IMAGE:-fdrio-base:bookworm}"
PACKAGES="python3,python3-venv,ca-certificates"
EXTRA_PACKAGES=""
FORCE=0
MIRROR="${MIRROR:-}"
for arg in "$@"; do
    case "$arg" in
        --force) FORCE=1 ;;
        MIRROR=*) MIRROR="${arg#MIRROR=}" ;;
        *) echo "usage: $0 [--force] [MIRROR=URL]" >&2; exit 2 ;;
    esac
done

if ((!FORCE)) && docker image inspect "$IMAGE" > /dev/null 2>&1; then
    echo "build-base-image: $IMAGE already exists (--force to rebuild)"
    exit 0
fi
if [[ -z "$MIRROR" ]]; then
    if ! MIRROR="$("$(dirname "${BASH_SOURCE[0]}")/debian-mirror.sh")"; then
        echo "build-base-image: this host's apt sources name no Debian archive; give one: $0 MIRROR=URL" >&2
        exit 1
    fi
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
