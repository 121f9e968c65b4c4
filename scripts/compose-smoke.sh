#!/usr/bin/env bash
# The docker compose demo run, for real, as CI does it: build what is missing
# (base image, wheelhouse, image), `docker compose up` with no arguments (the
# built-in demo sequence), wait for the four services to finish, then check
# the MCAP log they left in logs/: it reads back with the mcap library with
# CRCs validated and its Foxglove pose channel holds poses. Prints how long
# each stage took; exits non-zero on any failure.
#
# WHY a script and not a pytest test: it needs a Docker engine and takes
# minutes; .ci/run calls it after the test suite.
#
# Env: FDRIO_BASE_IMAGE (default fdrio-base:bookworm, built by
#      scripts/build-base-image.sh when missing; python:3.11-slim works where
#      a registry is reachable), FDRIO_SMOKE_TIMEOUT (seconds for the run,
#      default 1200), and every FDRIO_* variable docker-compose.yml reads.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export FDRIO_BASE_IMAGE="${FDRIO_BASE_IMAGE:-fdrio-base:bookworm}"
export FDRIO_IMAGE="${FDRIO_IMAGE:-fdrio:latest}"
TIMEOUT="${FDRIO_SMOKE_TIMEOUT:-1200}"
PY="$ROOT/.venv/bin/python"
SERVICES=(replay radar-odometry fusion logger)

if docker compose version > /dev/null 2>&1; then
    COMPOSE=(docker compose)
elif command -v docker-compose > /dev/null; then
    COMPOSE=(docker-compose)
else
    echo "compose-smoke: neither 'docker compose' nor 'docker-compose' is installed" >&2
    exit 1
fi
# The project name keeps this run's containers and network apart from a
# user's own `docker compose up` of the same checkout.
COMPOSE+=(--project-name fdrio-smoke)

TIMES=()
CURRENT=""
STARTED=0
stage() {  # stage NAME COMMAND...: run it (errexit applies inside), record its duration
    CURRENT="$1" STARTED=$SECONDS
    shift
    echo "== compose-smoke: $CURRENT"
    "$@"
    TIMES+=("$(printf '%-22s %4d s' "$CURRENT" $((SECONDS - STARTED)))")
    CURRENT=""
}
report() {
    local status=$?
    if [[ -n "$CURRENT" ]]; then
        TIMES+=("$(printf '%-22s %4d s  FAILED (exit %d)' "$CURRENT" $((SECONDS - STARTED)) "$status")")
    fi
    echo "== compose-smoke: stage times"
    printf '  %s\n' "${TIMES[@]}"
}
trap report EXIT

if [[ ! -x "$PY" ]]; then
    echo "compose-smoke: no venv at $ROOT/.venv (run scripts/test.sh or create it first)" >&2
    exit 1
fi

build_base() {
    if [[ "$FDRIO_BASE_IMAGE" == fdrio-base:* ]]; then
        FDRIO_BASE_IMAGE="$FDRIO_BASE_IMAGE" scripts/build-base-image.sh
    elif ! docker image inspect "$FDRIO_BASE_IMAGE" > /dev/null 2>&1; then
        echo "compose-smoke: base image $FDRIO_BASE_IMAGE is not present (docker pull it, or unset FDRIO_BASE_IMAGE)" >&2
        return 1
    fi
}
build_image() {
    # Explicit build (compose would not rebuild an existing image); the
    # layer cache makes it seconds when only the code changed.
    docker build --quiet -f deploy/Dockerfile --build-arg "BASE_IMAGE=$FDRIO_BASE_IMAGE" -t "$FDRIO_IMAGE" . > /dev/null
}

MARK="$(mktemp)"
run_compose() {
    mkdir -p logs
    "${COMPOSE[@]}" down --remove-orphans > /dev/null 2>&1 || true
    touch "$MARK"
    "${COMPOSE[@]}" up --no-build --detach
    local ids=() name id state failed=0 running deadline=$((SECONDS + TIMEOUT))
    for name in "${SERVICES[@]}"; do
        ids+=("$("${COMPOSE[@]}" ps -q "$name")")
    done
    # Done when every container has exited 0; failed as soon as one exits
    # non-zero (the others would wait for data forever) or at the deadline.
    while :; do
        running=0
        for id in "${ids[@]}"; do
            state="$(docker inspect --format '{{.State.Status}} {{.State.ExitCode}}' "$id")"
            case "$state" in
                "exited 0") ;;
                exited*) failed=1 ;;
                *) running=1 ;;
            esac
        done
        if ((failed || !running)); then break; fi
        if ((SECONDS > deadline)); then
            echo "compose-smoke: the run did not finish within $TIMEOUT s" >&2
            failed=1
            break
        fi
        sleep 2
    done
    for i in "${!SERVICES[@]}"; do
        echo "  ${SERVICES[$i]}: $(docker inspect --format '{{.State.Status}} (exit {{.State.ExitCode}})' "${ids[$i]}")"
    done
    if ((failed)); then
        "${COMPOSE[@]}" logs --no-color --tail=60 >&2 || true
    fi
    "${COMPOSE[@]}" down --remove-orphans > /dev/null 2>&1
    return "$failed"
}

check_mcap() {
    local log
    log="$(find logs -maxdepth 1 -name '*.mcap' -newer "$MARK" -size +0 | sort | tail -n 1)"
    rm -f "$MARK"
    if [[ -z "$log" ]]; then
        echo "compose-smoke: no new non-empty MCAP file in logs/" >&2
        return 1
    fi
    "$PY" - "$log" <<'EOF'
import sys
from mcap.reader import make_reader

path = sys.argv[1]
with open(path, "rb") as stream:
    reader = make_reader(stream, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        sys.exit(f"{path}: no summary section: the file was not finished")
    counts = {}
    for schema, channel, message in reader.iter_messages():  # reads every chunk: CRCs checked
        key = schema.name if schema is not None else channel.topic
        counts[key] = counts.get(key, 0) + 1
poses = counts.get("foxglove.PoseInFrame", 0)
print(f"  {path}: {sum(counts.values())} messages, {poses} foxglove.PoseInFrame poses")
if poses == 0:
    sys.exit(f"{path}: no pose on a foxglove.PoseInFrame channel (schemas seen: {sorted(counts)})")
EOF
}

stage "base image" build_base
stage "wheelhouse" scripts/build-wheelhouse.sh
stage "image build" build_image
stage "compose up (${FDRIO_SEQUENCE:-demo})" run_compose
stage "MCAP check" check_mcap
echo "== compose-smoke: OK"
