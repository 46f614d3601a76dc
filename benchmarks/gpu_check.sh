#!/usr/bin/env bash
# The GPU check of issue 12 item 6, as one prepared script: the quick GL benchmark with GL
# through EGL on an NVIDIA GPU (512² and 1920x1080) and the reference figures with Mitsuba's
# cuda_ad_rgb variant. The project never needs a GPU; this only measures one when there is one.
#
#   bash benchmarks/gpu_check.sh [OUTDIR]        (default: benchmarks/results/gpu-STAMP)
#
# Needs: an NVIDIA driver (nvidia-smi), EGL from that driver, and the project installed
# (`make setup` makes .venv; PYTHON=... picks another interpreter). Writes OUTDIR/gpu.txt
# (card, driver), gl.json, references.json and build.log, and prints the figures. Exit status
# 2, with one line, when there is no NVIDIA GPU or GL/Mitsuba would fall back to the CPU: a
# llvmpipe or llvm_ad_rgb number must never be recorded as the GPU's.
set -uo pipefail
cd "$(dirname "$0")/.."
out=${1:-benchmarks/results/gpu-$(date -u +%Y%m%d-%H%M%S)}
py=${PYTHON:-.venv/bin/python}
die() { echo "gpu_check: $*" >&2; exit 2; }

command -v nvidia-smi >/dev/null 2>&1 || die "no nvidia-smi on PATH: this check needs an NVIDIA GPU and its driver"
[ -x "$py" ] || command -v "$py" >/dev/null 2>&1 || die "no Python at $py: run 'make setup' first or set PYTHON"
card=$(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null | head -1)
[ -n "$card" ] || die "nvidia-smi lists no GPU"
mkdir -p "$out" || die "cannot create $out"
echo "$card" | tee "$out/gpu.txt"

# GL through the NVIDIA EGL driver (glvnd picks it when its vendor file is found).
for f in /usr/share/glvnd/egl_vendor.d/10_nvidia.json /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json; do
    if [ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ] && [ -f "$f" ]; then export __EGL_VENDOR_LIBRARY_FILENAMES=$f; fi
done
gl=$("$py" -c 'from rtcompare.gl.context import gl_info, is_software
i = gl_info(); print(("SOFTWARE " if is_software(i["renderer"]) else "") + i["renderer"] + ", " + i["version"])' 2>&1 | tail -1)
case "$gl" in
    SOFTWARE*|*rror*|*annot*) die "GL is not on the GPU here ($gl): set __EGL_VENDOR_LIBRARY_FILENAMES to the NVIDIA EGL vendor file" ;;
esac
echo "GL: $gl" | tee -a "$out/gpu.txt"

export RTCOMPARE_MITSUBA_VARIANT=cuda_ad_rgb
variant=$("$py" -c 'from rtcompare.reference.backend import init_mitsuba; print(init_mitsuba())' 2>&1 | tail -1)
[ "$variant" = cuda_ad_rgb ] || die "Mitsuba cannot use cuda_ad_rgb here ($variant)"
echo "Mitsuba: $variant" | tee -a "$out/gpu.txt"

status=0
"$py" -m benchmarks --quick --only gl,gl_techniques,tune --sizes 512,1920x1080 --out "$out/gl.json" || status=1
"$py" -m benchmarks --only reference_samples,reference_floor --out "$out/references.json" || status=1
# One whole reference set for one scene with the CUDA variant, into a scratch store (never the committed one).
{ time "$py" -m rtcompare references build box_on_plane --root "$out/store"; } >"$out/build.log" 2>&1 || status=1
tail -n 12 "$out/build.log"
exit $status
