# FD-RIO as four containers of one image, talking Zenoh peer to peer.
#
#   docker compose up          # replays the built-in demo sequence, leaves logs/*.mcap
#
# Settings (environment variables or a .env file beside this one; see
# deploy/DEPLOY.md):
#   FDRIO_DATA      host folder with datasets, mounted read-only at /data   (./data)
#   FDRIO_SEQUENCE  sequence folder inside FDRIO_DATA; empty = the demo     (empty)
#   FDRIO_RATE      replay speed: 1 real time, k x real time, 0 as fast as
#                   the pipeline takes it (lossless, nothing dropped)       (0)
#   FDRIO_MODE      delivery: lossless (evaluation) or live (real sensors)  (lossless)
#   FDRIO_VEHICLE   key namespace fdrio/<vehicle>/... and log file prefix   (demo)
#   FDRIO_LOGS      host folder for the MCAP logs                           (./logs)
#   FDRIO_CONFIG    host fdrio TOML file; /dev/null = the default preset (./deploy/fdrio.toml names it); a file with preset = "paper" = the paper's settings
#   FDRIO_UID/GID   user the services run as (own the logs as yourself)     (0/0)
#   FDRIO_IMAGE, FDRIO_BASE_IMAGE  image tag and the base it is built from
#
# Zenoh: the logger is the hub (listens on 7447 in its container; nothing is
# published on the host), the others connect to it by service name and gossip
# links them to each other directly (deploy/zenoh/compose-*.json5, baked into
# the image). Every service exits when the run is over; `up` then returns.
# Uses only Compose file features that both docker-compose 1.29 and
# `docker compose` v2 read.
# Mutual TLS and access control between the services, opt-in:
#   docker compose -f docker-compose.yml -f docker-compose.secure.yml up   (see that file)

x-fdrio: &fdrio
  image: ${FDRIO_IMAGE:-fdrio:latest}
  build:
    context: .
    dockerfile: deploy/Dockerfile
    args:
      BASE_IMAGE: ${FDRIO_BASE_IMAGE:-python:3.11-slim}
  user: "${FDRIO_UID:-0}:${FDRIO_GID:-0}"
  # A service that fails (crash, SIGKILL, exit != 0) is started again, at
  # most 5 times; the restarted one resumes from what the logger remembers
  # (README, Reliability). One that ends its run exits 0 and stays down.
  restart: on-failure:5
  init: true
  # Least privilege: nothing but the volumes and /tmp is writable, no
  # capabilities, no privilege gain (the services need none of them).
  read_only: true
  tmpfs: [/tmp]
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  stop_grace_period: 20s
  environment:
    FDRIO_VEHICLE: ${FDRIO_VEHICLE:-demo}
    FDRIO_MODE: ${FDRIO_MODE:-lossless}
    FDRIO_RATE: ${FDRIO_RATE:-0}
    FDRIO_SEQUENCE: ${FDRIO_SEQUENCE:-}
  volumes:
    - ${FDRIO_DATA:-./data}:/data:ro
    - ${FDRIO_LOGS:-./logs}:/logs
    - ${FDRIO_CONFIG:-./deploy/fdrio.toml}:/etc/fdrio/fdrio.toml:ro
    # the simulated demo sequence, made on the first start and kept
    - fdrio-cache:/var/cache/fdrio

services:
  logger:
    <<: *fdrio
    command:
      - sh
      - -c
      - >-
        exec fdrio service logger --config /etc/fdrio/fdrio.toml --vehicle "$$FDRIO_VEHICLE"
        --zenoh-config /etc/fdrio/zenoh/compose-hub.json5
        --out "/logs/$$FDRIO_VEHICLE-$$(date -u +%Y%m%dT%H%M%SZ).mcap"

  radar-odometry:
    <<: *fdrio
    depends_on: [logger]
    command:
      - sh
      - -c
      - >-
        exec fdrio service radar_odometry --config /etc/fdrio/fdrio.toml
        --vehicle "$$FDRIO_VEHICLE" --mode "$$FDRIO_MODE"
        --zenoh-config /etc/fdrio/zenoh/compose-peer.json5

  fusion:
    <<: *fdrio
    depends_on: [logger]
    command:
      - sh
      - -c
      - >-
        exec fdrio service fusion --config /etc/fdrio/fdrio.toml
        --vehicle "$$FDRIO_VEHICLE" --mode "$$FDRIO_MODE"
        --zenoh-config /etc/fdrio/zenoh/compose-peer.json5

  replay:
    <<: *fdrio
    depends_on: [logger, radar-odometry, fusion]
    # An empty FDRIO_SEQUENCE replays the built-in demo sequence, simulated
    # into the cache volume on the first start (about a minute) and reused.
    command:
      - sh
      - -c
      - >-
        if [ -n "$$FDRIO_SEQUENCE" ]; then seq="/data/$$FDRIO_SEQUENCE";
        else seq="$$(python3 -c 'from fdrio.cli.demo import demo_sequence_path; print(demo_sequence_path())')" || exit 1; fi;
        exec fdrio service replay "$$seq" --config /etc/fdrio/fdrio.toml
        --vehicle "$$FDRIO_VEHICLE" --mode "$$FDRIO_MODE" --rate "$$FDRIO_RATE"
        --zenoh-config /etc/fdrio/zenoh/compose-peer.json5

volumes:
  fdrio-cache:
