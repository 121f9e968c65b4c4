# FD-RIO: one image for every service (`fdrio service NAME`) and the CLI.
#
# Build (from the repository root, after scripts/build-wheelhouse.sh):
#   docker build -f deploy/Dockerfile -t fdrio .                       # python:3.11-slim base
#   docker build -f deploy/Dockerfile -t fdrio \
#       --build-arg BASE_IMAGE=fdrio-base:bookworm .                   # no registry: scripts/build-base-image.sh
#
# Python packages come only from ./wheelhouse (no index is contacted), so the
# build works offline and installs the versions the test suite ran with. The
# layers are ordered for the cache: base -> dependency wheels -> fdrio code,
# so editing the code rebuilds only the last, small layers.
# Works with the classic builder (no BuildKit-only syntax): the Docker engine
# here is 20.10 without buildx.

ARG BASE_IMAGE=python:3.11-slim

# --- dependencies: a venv with the pinned wheelhouse closure ---------------
FROM ${BASE_IMAGE} AS deps
# Debian's python3 is /usr/bin/python3, python:3.11-slim's /usr/local/bin/python3:
# a venv at a fixed path hides the difference from everything after.
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
COPY wheelhouse/ /wheels/
RUN python3 -m venv /opt/venv \
 && /opt/venv/bin/pip install --no-index --find-links /wheels -r /wheels/requirements.txt

# --- fdrio itself, built from the source into a wheel ----------------------
FROM deps AS build
# README.md* : the long description, when the checkout has one (no error when absent)
COPY pyproject.toml README.md* /src/
COPY common/ /src/common/
COPY services/ /src/services/
RUN /opt/venv/bin/pip wheel --no-index --find-links /wheels --no-deps --wheel-dir /dist /src

# --- runtime: base + venv + fdrio, without the wheelhouse ------------------
FROM ${BASE_IMAGE}
ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    FDRIO_CACHE=/var/cache/fdrio \
    NUMBA_CACHE_DIR=/var/cache/fdrio/numba \
    MPLCONFIGDIR=/tmp/matplotlib
COPY --from=deps /opt/venv /opt/venv
COPY --from=build /dist/ /dist/
# The Zenoh configurations the services start with (docker-compose.yml).
COPY deploy/zenoh/ /etc/fdrio/zenoh/
RUN /opt/venv/bin/pip install --no-index --no-deps /dist/fdrio-*.whl \
 && rm -rf /dist \
 && mkdir -p /data /logs /var/cache/fdrio \
 && python3 -c "import cv2, pyfftw, zenoh, fdrio" \
 && python3 -c "from fdrio.datasets.png_fast import compile_decoder; compile_decoder()" \
 && python3 -c "from fdrio.fusion.kf import warm_up; warm_up()" \
 && python3 -c "from fdrio.radar.motion import source_maps; source_maps()" \
 && chmod -R a+rwX /var/cache/fdrio/numba \
 && chmod 1777 /logs /var/cache/fdrio
WORKDIR /logs
CMD ["fdrio", "--help"]
