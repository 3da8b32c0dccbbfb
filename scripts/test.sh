#!/usr/bin/env bash
# Install with the test and export extras (the ONNX test needs onnxruntime), then run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test,export
exec .venv/bin/python -m pytest "$@"
