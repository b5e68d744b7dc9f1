#!/usr/bin/env bash
# Make .venv-blender/ with Blender as a Python module (bpy from PyPI) for the fidelity benchmark
# against an independent renderer (bench/bench_fidelity.py --blender). Its own environment: bpy
# pins its own numpy, and it needs exactly Python 3.11 (bpy 5.0). ~1.5 GB, a few minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON311:-python3.11}
if [ ! -x .venv-blender/bin/python ]; then
    "$PY" -m venv .venv-blender
fi
pipi() { .venv-blender/bin/python -m pip install -q "$@" 2>&1 | { grep -v "is ignored: it is neither" || true; }; }
pipi bpy==5.0.1
.venv-blender/bin/python -c "import bpy; print('[setup] Blender', bpy.app.version_string, 'as a module')"
