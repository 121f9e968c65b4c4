#!/usr/bin/env bash
# Make a test certificate authority and one certificate per FD-RIO service,
# for Zenoh's mutual TLS (deploy/zenoh/secure-*.json5).
#
# WHY: with mutual TLS every session presents a certificate signed by the
# vehicle's CA, and the access list in the secure configs admits sessions by
# the common name (CN) of that certificate. This script makes such a CA and
# the certificates with openssl, for tests, the docker compose secure setup
# and bench trials. For a real vehicle, issue the certificates from your own
# CA the same way (same CNs) and keep its key off the vehicle.
#
# Usage: scripts/make-test-certs.sh DIR [EXTRA_NAME...]
#   DIR         folder for the files (created; never inside a git checkout
#               unless ignored: the keys are secrets)
#   EXTRA_NAME  more certificates of the same CA (the tests make "fdrio-stranger",
#               a valid certificate whose CN is not in the access list)
# Writes: DIR/ca.pem, DIR/ca-key.pem, and DIR/NAME.pem + DIR/NAME-key.pem for
#   fdrio-replay, fdrio-radar-odometry, fdrio-fusion, fdrio-logger and every
#   EXTRA_NAME. An existing CA in DIR is reused and existing certificates are
#   kept, so a later run with a new name adds it to the same fleet.
# Each certificate is valid for localhost, 127.0.0.1 and the docker compose
# service name (its name without "fdrio-"), as server and as client.
# Env: FDRIO_CERT_DAYS (validity, default 365)
set -euo pipefail

SERVICES=(fdrio-replay fdrio-radar-odometry fdrio-fusion fdrio-logger)
DAYS="${FDRIO_CERT_DAYS:-365}"

if [[ $# -lt 1 || "$1" == -* ]]; then
    echo "usage: $0 DIR [EXTRA_NAME...]" >&2
    exit 2
fi
if ! command -v openssl > /dev/null; then
    echo "make-test-certs: openssl is not installed (apt-get install -y openssl)" >&2
    exit 1
fi
DIR="$1"
shift
for name in "$@"; do
    if [[ ! "$name" =~ ^[a-z0-9][a-z0-9-]*$ ]]; then
        echo "make-test-certs: '$name' is not a valid name (lower-case letters, digits, '-')" >&2
        exit 2
    fi
done
mkdir -p "$DIR"
umask 077  # the keys are readable by their owner only
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

# openssl, its chatter kept unless it fails
quiet_openssl() { openssl "$@" 2> "$WORK/openssl.log" || { cat "$WORK/openssl.log" >&2; return 1; }; }
# P-256 keys: small, fast, and accepted by rustls (Zenoh's TLS).
new_key() { quiet_openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1"; }

if [[ ! -f "$DIR/ca.pem" ]]; then
    new_key "$DIR/ca-key.pem"
    openssl req -x509 -new -key "$DIR/ca-key.pem" -sha256 -days "$DAYS" -subj "/CN=fdrio-test-ca" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$DIR/ca.pem"
    echo "make-test-certs: new CA $DIR/ca.pem"
fi

for name in "${SERVICES[@]}" "$@"; do
    if [[ -f "$DIR/$name.pem" ]]; then
        continue
    fi
    new_key "$DIR/$name-key.pem"
    openssl req -new -key "$DIR/$name-key.pem" -subj "/CN=$name" -out "$WORK/$name.csr"
    cat > "$WORK/$name.ext" << EOF
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature
extendedKeyUsage = serverAuth, clientAuth
subjectAltName = DNS:localhost, IP:127.0.0.1, DNS:${name#fdrio-}, DNS:$name
EOF
    quiet_openssl x509 -req -in "$WORK/$name.csr" -CA "$DIR/ca.pem" -CAkey "$DIR/ca-key.pem" -CAcreateserial \
        -CAserial "$WORK/ca.srl" -days "$DAYS" -sha256 -extfile "$WORK/$name.ext" -out "$DIR/$name.pem"
    openssl verify -CAfile "$DIR/ca.pem" "$DIR/$name.pem" > /dev/null
    echo "make-test-certs: $DIR/$name.pem (CN=$name)"
done
# certificates are public; the CA certificate must be readable by every service
chmod 644 "$DIR"/*.pem
chmod 600 "$DIR"/*-key.pem
