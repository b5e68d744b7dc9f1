#!/usr/bin/env bash
# Gather here what bench/gpu_check.py needs on a GPU machine that has Python 3.12 and torch but
# no network and none of this pack's dependencies, into .gpu/ (git-ignored, carried with the
# working tree):
#   .gpu/whl/      cp312 manylinux wheels of the pure-pip dependencies the check imports
#                  (trimesh, xatlas, kornia + kornia_rs, torchsde + trampoline). Embree and
#                  OpenImageIO are imported lazily by the pack and are left out.
#   .gpu/comfyui/  the ComfyUI source files an in-process SD1.5 run imports (listed by importing
#                  them here: about 175 files, 2.5 MB of the 33 MB tree; no tokenizer data).
# Then, on the GPU machine, from the repository root:
#   bash scripts/gpu_bundle.sh --install   # pip-installs .gpu/whl into /tmp/gpu-site, no network
#   PYTHONPATH=/tmp/gpu-site python3 bench/gpu_check.py --comfyui .gpu/comfyui
# Needs scripts/setup.sh's .venv here (its ComfyUI copy is the source of .gpu/comfyui).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=.gpu
WHEELS="trimesh==5.2.5 xatlas==0.0.11 kornia==0.9.2 kornia_rs==0.2.0 torchsde==0.2.6 trampoline==0.1.2"

if [ "${1:-}" = "--install" ]; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
        --target /tmp/gpu-site "$OUT"/whl/*.whl
    echo "[gpu_bundle] installed into /tmp/gpu-site: export PYTHONPATH=/tmp/gpu-site"
    exit 0
fi

[ -x .venv/bin/python ] || { echo "[gpu_bundle] run scripts/setup.sh first" >&2; exit 2; }
rm -rf "$OUT" && mkdir -p "$OUT/whl"
echo "[gpu_bundle] wheels for CPython 3.12, manylinux x86_64"
# shellcheck disable=SC2086
.venv/bin/python -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 --platform manylinux1_x86_64 --platform any \
    -d "$OUT/whl" $WHEELS 2>&1 | { grep -v "is ignored: it is neither" || true; }

echo "[gpu_bundle] the ComfyUI files an in-process SD1.5 run imports"
.venv/bin/python bench/gpu_check.py --copy-comfyui "$OUT/comfyui"
du -sh "$OUT"/whl "$OUT"/comfyui | sed 's/^/[gpu_bundle] /'
total=$(du -sm "$OUT" | cut -f1)
echo "[gpu_bundle] .gpu/ is ${total} MiB (the working tree that travels must stay under 64 MiB)"
