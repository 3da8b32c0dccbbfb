#!/usr/bin/env bash
# Regenerate requirements.lock from a fresh environment resolved from pyproject.toml's ranges.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp="$(mktemp -d)"
python3.11 -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install --quiet -e ".[test,export,navigate]"
{ echo "# Pinned versions for reproducible installs (pip install -c requirements.lock). Regenerate with scripts/lock.sh."
  "$tmp/venv/bin/pip" freeze --exclude-editable | grep -vi '^sfmnn'; } > requirements.lock
rm -rf "$tmp"
