#!/bin/sh
# Installs the Debian packages rtcompare needs when they are missing; prints
# nothing when everything is present.
#   libllvm19      Dr.Jit (Mitsuba's LLVM backend) needs libLLVM >= 16; Debian 12
#                  ships 14/15 by default, with which Mitsuba aborts the process.
#   libegl1, libegl-mesa0, libgl1-mesa-dri
#                  headless OpenGL through EGL (Mesa llvmpipe) for the GL renderer.
#   chromium       the report's real-browser check (tests/test_browser.py, rtcompare report --check-browser).
# And one upgrade, not a requirement: on Debian 12 (bookworm), Mesa from
# bookworm-backports (25.0) instead of the release's 22.3. Its llvmpipe draws the
# GL frame 15-22 % faster with the same scores (README, "The GL implementation");
# RTCOMPARE_SYSTEM_MESA=keep leaves the system's Mesa as it is. An upgrade that
# cannot be made (not root, no network) is one line on stderr, never a failure.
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

# Mesa older than MESA_MIN on bookworm, where bookworm-backports has a newer one.
MESA_MIN=24
BACKPORTS_LIST=${RTCOMPARE_APT_SOURCES_DIR:-/etc/apt/sources.list.d}/rtcompare-bookworm-backports.list
HINT_SHOWN=${XDG_CACHE_HOME:-${HOME:-/tmp}/.cache}/rtcompare/mesa-hint-shown
mesa_upgrade=""
codename=$(sed -n 's/^VERSION_CODENAME=//p' "${RTCOMPARE_OS_RELEASE:-/etc/os-release}" 2>/dev/null | tr -d '"' || true)
if [ "${RTCOMPARE_SYSTEM_MESA:-}" != keep ] && [ "$codename" = bookworm ]; then
    mesa=$(dpkg-query -W -f='${Version}' libgl1-mesa-dri 2>/dev/null || true)
    major=$(echo "$mesa" | sed -n 's/^\([0-9][0-9]*\)\..*/\1/p')
    # Not installed yet (major empty): the install below takes it from backports too.
    if [ -z "$major" ] || [ "$major" -lt "$MESA_MIN" ]; then
        mesa_upgrade="libegl-mesa0 libgl1-mesa-dri"
    fi
fi

[ -z "$need" ] && [ -z "$mesa_upgrade" ] && exit 0

if [ "$(id -u)" != 0 ]; then
    if [ -n "$need" ]; then
        echo "rtcompare: missing system packages; install them with: sudo apt-get install$need" >&2
        exit 2
    fi
    # Said once per user: the upgrade is optional and set-up is otherwise silent.
    if [ ! -e "$HINT_SHOWN" ]; then
        echo "rtcompare: Mesa ${mesa:-?} is installed; 'sudo sh tools/system-deps.sh' upgrades it from bookworm-backports (a faster llvmpipe, the same scores)" >&2
        mkdir -p "$(dirname "$HINT_SHOWN")" && : >"$HINT_SHOWN" || true
    fi
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
log=$(mktemp)
if [ -n "$mesa_upgrade" ] && [ ! -e "$BACKPORTS_LIST" ]; then
    keyring=/usr/share/keyrings/debian-archive-keyring.gpg
    signed=""
    [ -e "$keyring" ] && signed="[signed-by=$keyring] "
    echo "deb ${signed}http://deb.debian.org/debian bookworm-backports main" >"$BACKPORTS_LIST"
fi
if ! apt-get update -qq >"$log" 2>&1; then
    if [ -n "$mesa_upgrade" ]; then
        # A source that cannot be read would break every later apt-get update.
        rm -f "$BACKPORTS_LIST"
        mesa_upgrade=""
        echo "rtcompare: bookworm-backports cannot be read; going on with the system's Mesa" >&2
        apt-get update -qq >"$log" 2>&1 || true
    fi
fi
if [ -n "$need" ]; then
    echo "rtcompare: installing system packages:$need"
    # shellcheck disable=SC2086
    if ! apt-get install -y -qq --no-install-recommends $need >"$log" 2>&1; then
        cat "$log" >&2
        rm -f "$log"
        echo "rtcompare: apt-get could not install:$need" >&2
        exit 2
    fi
fi
if [ -n "$mesa_upgrade" ]; then
    echo "rtcompare: upgrading Mesa ${mesa:-(new)} from bookworm-backports (RTCOMPARE_SYSTEM_MESA=keep to skip)"
    # shellcheck disable=SC2086
    if ! apt-get install -y -qq --no-install-recommends -t bookworm-backports $mesa_upgrade >"$log" 2>&1; then
        tail -n 3 "$log" >&2
        echo "rtcompare: the Mesa upgrade failed; going on with the system's Mesa" >&2
    fi
fi
rm -f "$log"
