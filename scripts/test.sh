#!/usr/bin/env bash
# Install with the test, export and navigate extras (the ONNX test needs onnxruntime, the navigation tests navground), lint (ruff), check the
# floors' import rules (import-linter, docs/architecture.md), then run the test suite on every core.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test,export,navigate
.venv/bin/ruff check --quiet .
out="$(.venv/bin/lint-imports --no-cache 2>&1)" || { echo "$out"; exit 1; }  # its report only when a rule breaks
# One worker per core (pytest-xdist), a test file's tests together on one worker (module fixtures built once): the suite is
# mostly single-threaded Python and compilation. SFMNN_TEST_WORKERS=0 runs it in this process (a debugger, a profiler).
exec .venv/bin/python -m pytest -n "${SFMNN_TEST_WORKERS:-auto}" --dist loadfile "$@"
