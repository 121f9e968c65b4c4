#!/usr/bin/env bash
# Print the URI of the Debian archive this host's apt uses (for debootstrap).
#
# WHY: scripts/build-base-image.sh debootstraps from a Debian mirror, and the
# right one is the one the host already uses (a local mirror or proxy, or the
# only one a firewall lets through); no host name is written into the project.
#
# Usage: scripts/debian-mirror.sh [APT_DIR]      (default /etc/apt)
# Reads APT_DIR/sources.list and APT_DIR/sources.list.d/*.list (one-line
# `deb [options] URI SUITE COMPONENT...`) and *.sources (deb822 stanzas:
# Types, URIs, Suites, Components, Enabled), in the order apt reads them, and
# prints the first binary (`deb`) entry of the main archive: a release suite
# (a plain name such as bookworm: not -security, -updates or -backports), the
# `main` component, and "debian" in the URI, which is not the security archive.
# Exits 1 with a message naming what was read when there is none.
set -euo pipefail

APT_DIR="${1:-/etc/apt}"
files=()
[[ -f "$APT_DIR/sources.list" ]] && files+=("$APT_DIR/sources.list")
for file in "$APT_DIR"/sources.list.d/*; do
    case "$file" in
        *.list | *.sources) [[ -f "$file" ]] && files+=("$file") ;;
    esac
done

# Each entry as one line "URI SUITE HAS_MAIN", both formats.
entries() {
    local file
    for file in "${files[@]}"; do
        case "$file" in
            *.sources)
                awk '
                    function flush(   n, m, a, b, uri, suite) {
                        if (f["types"] ~ /(^| )deb( |$)/ && tolower(f["enabled"]) != "no") {
                            n = split(f["uris"], uri, " ")
                            m = split(f["suites"], suite, " ")
                            for (a = 1; a <= n; a++)
                                for (b = 1; b <= m; b++)
                                    print uri[a], suite[b], ((" " f["components"] " ") ~ / main /)
                        }
                        delete f
                        key = ""
                    }
                    /^[ \t]*#/ { next }
                    /^[ \t]*$/ { flush(); next }
                    /^[ \t]/ { if (key != "") f[key] = f[key] " " $0; next }  # continuation line
                    {
                        key = tolower(substr($0, 1, index($0, ":") - 1))
                        f[key] = substr($0, index($0, ":") + 1)
                        gsub(/[ \t]+/, " ", f[key])
                        gsub(/^ | $/, "", f[key])
                    }
                    END { flush() }
                ' "$file"
                ;;
            *)
                awk '
                    { sub(/#.*/, "") }
                    $1 == "deb" {
                        i = 2
                        if ($i ~ /^\[/) { while ($i !~ /\]$/ && i < NF) i++; i++ }  # [options]
                        main = 0
                        for (j = i + 2; j <= NF; j++) if ($j == "main") main = 1
                        print $i, $(i + 1), main
                    }
                ' "$file"
                ;;
        esac
    done
}

mirror="$(entries | awk '
    $3 == 1 && $2 !~ /[-\/]/ && tolower($1) ~ /debian/ && tolower($1) !~ /security/ && $1 !~ /^cdrom:/ {
        sub(/\/+$/, "", $1); print $1; exit
    }')"
if [[ -z "$mirror" ]]; then
    echo "debian-mirror: no Debian archive entry (deb URI RELEASE main) in ${files[*]:-$APT_DIR/sources.list and $APT_DIR/sources.list.d/*.list|*.sources (none found)}" >&2
    exit 1
fi
echo "$mirror"
