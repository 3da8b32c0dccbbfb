#!/usr/bin/env bash
# Install with the test, export and navigate extras (the ONNX test needs onnxruntime, the navigation tests navground), lint (ruff), check the
# floors' import rules (import-linter, docs/architecture.md), then run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test,export,navigate
.venv/bin/ruff check --quiet .
out="$(.venv/bin/lint-imports --no-cache 2>&1)" || { echo "$out"; exit 1; }  # its report only when a rule breaks
exec .venv/bin/python -m pytest "$@"
