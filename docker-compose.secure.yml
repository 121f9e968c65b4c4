# Opt-in: mutual TLS and access control between the four containers.
#
#   scripts/make-test-certs.sh certs                                    # once: a test CA and the certificates
#   docker compose -f docker-compose.yml -f docker-compose.secure.yml up  # or docker-compose (1.29) with the same -f
#
# An override file, not a compose profile: profiles only switch services on
# and off, while this changes how the same four services talk. It uses the
# zenoh configs the tests use (deploy/zenoh/secure-hub.json5 and
# secure-peer.json5): every link is TLS, every container presents its own
# certificate, and only the four services' certificates may publish or
# subscribe on fdrio/**. The secure configs are mounted over the plain ones
# at the paths the commands of docker-compose.yml name, so those commands stay
# the same. Each container gets the CA certificate and its own certificate and
# key only, read-only.
#
# Settings (besides those of docker-compose.yml):
#   FDRIO_TLS   host folder with ca.pem and fdrio-<service>.pem / -key.pem   (./certs)
# The keys are readable by their owner only: run the services as that user
# (FDRIO_UID=$(id -u) FDRIO_GID=$(id -g)); with no capabilities, a container's
# root cannot read another user's files.

x-peer-environment: &peer-environment
  FDRIO_ZENOH_HUB: logger:7447
  FDRIO_ZENOH_LISTEN: 0.0.0.0:7447

services:
  logger:
    environment:
      FDRIO_TLS_NAME: fdrio-logger
      FDRIO_ZENOH_LISTEN: 0.0.0.0:7447
    volumes:
      - ./deploy/zenoh/secure-hub.json5:/etc/fdrio/zenoh/compose-hub.json5:ro
      - ${FDRIO_TLS:-./certs}/ca.pem:/etc/fdrio/tls/ca.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-logger.pem:/etc/fdrio/tls/fdrio-logger.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-logger-key.pem:/etc/fdrio/tls/fdrio-logger-key.pem:ro

  radar-odometry:
    environment:
      <<: *peer-environment
      FDRIO_TLS_NAME: fdrio-radar-odometry
    volumes:
      - ./deploy/zenoh/secure-peer.json5:/etc/fdrio/zenoh/compose-peer.json5:ro
      - ${FDRIO_TLS:-./certs}/ca.pem:/etc/fdrio/tls/ca.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-radar-odometry.pem:/etc/fdrio/tls/fdrio-radar-odometry.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-radar-odometry-key.pem:/etc/fdrio/tls/fdrio-radar-odometry-key.pem:ro

  fusion:
    environment:
      <<: *peer-environment
      FDRIO_TLS_NAME: fdrio-fusion
    volumes:
      - ./deploy/zenoh/secure-peer.json5:/etc/fdrio/zenoh/compose-peer.json5:ro
      - ${FDRIO_TLS:-./certs}/ca.pem:/etc/fdrio/tls/ca.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-fusion.pem:/etc/fdrio/tls/fdrio-fusion.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-fusion-key.pem:/etc/fdrio/tls/fdrio-fusion-key.pem:ro

  replay:
    environment:
      <<: *peer-environment
      FDRIO_TLS_NAME: fdrio-replay
    volumes:
      - ./deploy/zenoh/secure-peer.json5:/etc/fdrio/zenoh/compose-peer.json5:ro
      - ${FDRIO_TLS:-./certs}/ca.pem:/etc/fdrio/tls/ca.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-replay.pem:/etc/fdrio/tls/fdrio-replay.pem:ro
      - ${FDRIO_TLS:-./certs}/fdrio-replay-key.pem:/etc/fdrio/tls/fdrio-replay-key.pem:ro
