#!/bin/sh
# Installs the Debian packages rtcompare needs when they are missing; prints
# nothing when everything is present.
#   libllvm19      Dr.Jit (Mitsuba's LLVM backend) needs libLLVM >= 16; Debian 12
#                  ships 14/15 by default, with which Mitsuba aborts the process.
#   libegl1, libegl-mesa0, libgl1-mesa-dri
#                  headless OpenGL through EGL (Mesa llvmpipe) for the GL renderer.
#   chromium       the report's real-browser check (tests/test_browser.py, rtcompare report --check-browser).
set -eu

need=""
libdirs="/usr/lib/x86_64-linux-gnu /usr/lib/aarch64-linux-gnu /usr/lib64 /usr/lib /usr/local/lib"

have_llvm16() {
    for d in $libdirs; do
        for f in "$d"/libLLVM-*.so* "$d"/libLLVM.so.*; do
            [ -e "$f" ] || continue
            v=$(basename "$f" | sed -n 's/^libLLVM[-.]\(so\.\)\{0,1\}\([0-9][0-9]*\).*/\2/p')
            [ -n "$v" ] && [ "$v" -ge 16 ] && return 0
        done
    done
    return 1
}
have_lib() {
    for d in $libdirs; do
        for f in "$d"/$1; do [ -e "$f" ] && return 0; done
    done
    return 1
}

have_llvm16 || need="$need libllvm19"
have_lib 'libEGL.so.1' || need="$need libegl1"
have_lib 'libEGL_mesa.so.0' || need="$need libegl-mesa0"
have_lib 'dri/swrast_dri.so' || need="$need libgl1-mesa-dri"
command -v chromium >/dev/null 2>&1 || need="$need chromium"

[ -z "$need" ] && exit 0

if [ "$(id -u)" != 0 ]; then
    echo "rtcompare: missing system packages; install them with: sudo apt-get install$need" >&2
    exit 2
fi
echo "rtcompare: installing system packages:$need"
export DEBIAN_FRONTEND=noninteractive
log=$(mktemp)
# shellcheck disable=SC2086
if ! { apt-get update -qq && apt-get install -y -qq --no-install-recommends $need; } >"$log" 2>&1; then
    cat "$log" >&2
    rm -f "$log"
    echo "rtcompare: apt-get could not install:$need" >&2
    exit 2
fi
rm -f "$log"
