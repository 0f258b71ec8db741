#!/usr/bin/env bash
# Provide onnxruntime headers + library in cpp/third_party/onnxruntime/{include,lib}.
#
# Headers: Debian trixie's libonnxruntime-dev, downloaded with a private apt configuration (own
# sources list, state and cache) and unpacked with `dpkg -x`; nothing is installed on the system.
# Library: a COPY of the libonnxruntime.so.1.x shipped inside the onnxruntime Python wheel of
# $PYTHON, so that the binaries built against it (RUNPATH third_party/onnxruntime/lib) survive a
# `pip install -U` or a deleted venv. Older headers work with a newer library because the C API is
# versioned (see ORT_API_VERSION checks). Idempotent: re-running with the same wheel does nothing;
# another wheel version (or different bytes) replaces the copy.
set -euo pipefail

PYTHON=${PYTHON:-python3}
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
DEST="$HERE/third_party/onnxruntime"
WORK="$HERE/third_party/apt-trixie"
KEYRING=${TRIXIE_KEYRING:-/usr/share/keyrings/debian-archive-keyring.gpg}
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}

log() { echo "+ $*" >&2; }

fetch_headers() {
    if [[ -f "$DEST/include/onnxruntime_cxx_api.h" ]]; then
        log "headers already in $DEST/include"
        return
    fi
    [[ -r "$KEYRING" ]] || { echo "error: no Debian archive keyring at $KEYRING" \
        "(install debian-archive-keyring or set TRIXIE_KEYRING)" >&2; exit 1; }
    mkdir -p "$WORK"/{etc/sources.list.d,etc/preferences.d,state/lists/partial,cache/archives/partial,deb}
    : > "$WORK/state/status"
    echo "deb [signed-by=$KEYRING] $MIRROR trixie main" > "$WORK/etc/sources.list"
    local apt_opts=(
        -o "Dir::Etc::SourceList=$WORK/etc/sources.list"
        -o "Dir::Etc::SourceParts=$WORK/etc/sources.list.d"
        -o "Dir::Etc::PreferencesParts=$WORK/etc/preferences.d"
        -o "Dir::State=$WORK/state"
        -o "Dir::State::status=$WORK/state/status"
        -o "Dir::Cache=$WORK/cache"
        -o "APT::Architecture=$(dpkg --print-architecture)"
        -o "Debug::NoLocking=1"
        -o "APT::Sandbox::User=$(id -un)"
    )
    log apt-get update "(private trixie configuration in $WORK)"
    apt-get "${apt_opts[@]}" -q update
    log apt-get download libonnxruntime-dev
    (cd "$WORK/deb" && rm -f ./*.deb && apt-get "${apt_opts[@]}" -q download libonnxruntime-dev)
    local deb
    deb=$(ls "$WORK"/deb/libonnxruntime-dev_*.deb)
    log dpkg -x "$deb"
    rm -rf "$WORK/root" && dpkg -x "$deb" "$WORK/root"
    local inc
    inc=$(dirname "$(find "$WORK/root" -name onnxruntime_cxx_api.h | head -n1)")
    [[ -f "$inc/onnxruntime_cxx_api.h" ]] || { echo "error: no onnxruntime headers in $deb" >&2; exit 1; }
    mkdir -p "$DEST/include"
    cp -r "$inc"/. "$DEST/include/"
    basename "$deb" > "$DEST/include/SOURCE"
}

copy_library() {
    local capi lib name
    capi="$("$PYTHON" -c 'import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))')/capi"
    lib=$(ls "$capi"/libonnxruntime.so.1.* 2>/dev/null | head -n1 || true)
    [[ -n "$lib" ]] || { echo "error: no libonnxruntime.so.1.* in $capi (pip install onnxruntime for $PYTHON)" >&2; exit 1; }
    name=$(basename "$lib")
    mkdir -p "$DEST/lib"
    if [[ -f "$DEST/lib/$name" && ! -L "$DEST/lib/$name" ]] && cmp -s "$lib" "$DEST/lib/$name" \
        && [[ "$(readlink "$DEST/lib/libonnxruntime.so.1")" == "$name" ]] \
        && [[ "$(readlink "$DEST/lib/libonnxruntime.so")" == "$name" ]]; then
        log "library $name already in $DEST/lib"
        return
    fi
    # Another wheel's copy, or the links into a wheel that older versions of this script made.
    find "$DEST/lib" -maxdepth 1 -name 'libonnxruntime.so*' -delete
    # Copy next to the destination, then rename: a half-written file never carries the name.
    cp "$lib" "$DEST/lib/.$name.tmp"
    mv -f "$DEST/lib/.$name.tmp" "$DEST/lib/$name"
    # The soname link is what the dynamic loader asks for, the plain .so link what the linker
    # asks for; both point at the copy, inside third_party.
    ln -sfn "$name" "$DEST/lib/libonnxruntime.so.1"
    ln -sfn "$name" "$DEST/lib/libonnxruntime.so"
    log "library $lib copied to $DEST/lib"
}

fetch_headers
copy_library
echo "onnxruntime ready: $DEST (headers $(cat "$DEST/include/SOURCE"), library $(basename "$(readlink "$DEST/lib/libonnxruntime.so.1")"))"
