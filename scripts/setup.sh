#!/usr/bin/env bash
# Create .venv (Python 3.11, or $PYTHON: 3.12 and 3.13 work) and install sfmnn with pinned dependencies. Idempotent: it re-installs only
# when pyproject.toml or requirements.lock changed. Usage: scripts/setup.sh [extra,...]
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
python="${PYTHON:-python3.11}"
command -v "$python" >/dev/null || python=python3
[ -x .venv/bin/python ] || "$python" -m venv .venv
stamp=".venv/.sfmnn-installed${extras:+-$extras}"
want="$(cat pyproject.toml requirements.lock | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -c requirements.lock -e ".${extras:+[$extras]}"
  echo "$want" > "$stamp"
fi
