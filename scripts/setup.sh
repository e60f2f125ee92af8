#!/usr/bin/env bash
# Set up a fresh machine: a virtual environment in .venv with aerofdi and its test tools.
# PyTorch goes in first, as the CPU build where there is no GPU, so that the package's
# `torch>=` requirement is already met and pip does not pull a multi-GB CUDA build.
# On a machine whose default index serves CUDA wheels, set TORCH_INDEX_URL to PyTorch's CPU index.
set -euo pipefail
cd "$(dirname "$0")/.."

quiet() { "$@" 2>&1 | { grep -v "is ignored: it is neither" || true; }; }

[ -x .venv/bin/python ] || "${PYTHON:-python3}" -m venv .venv
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
  if command -v nvidia-smi >/dev/null 2>&1; then
    quiet .venv/bin/pip install -q "torch>=2.2"
  else
    quiet .venv/bin/pip install -q "torch==2.13.0" ${TORCH_INDEX_URL:+--index-url "$TORCH_INDEX_URL"}
  fi
fi
quiet .venv/bin/pip install -q -e ".[test]"
.venv/bin/python -c "import aerofdi, torch; print(f'aerofdi {aerofdi.__version__}, torch {torch.__version__}')"
