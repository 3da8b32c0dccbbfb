#!/usr/bin/env bash
# Mutation testing (mutmut) on named modules with only the tests that exercise them; not part of CI.
# Usage: scripts/mutation.sh [--again] MODULE...   e.g. scripts/mutation.sh src/sfmnn/world/geometry.py
# --again: after adding tests, copy tests/ into the module's last run and re-run only the mutants it did not kill.
# Each module runs in its own copy of the project under build/mutation/<module>/ (mutmut mutates a copy of
# src/ there, never the working tree), one mutant at a time (2 cores shared), and its survivors (every mutant
# not killed, with its diff) go to build/mutation/<module>.survivors.txt; the scores go to build/mutation/scores.txt.
# The copy has no ../shared/data beside it, so the tests that read the real data skip: a mutant counts as killed
# only by the tests that stand alone. Needs the test extra (scripts/setup.sh test); $PYTHON picks another interpreter.
set -euo pipefail
cd "$(dirname "$0")/.."
python="$(realpath -s "$(command -v "${PYTHON:-.venv/bin/python}")")"  # absolute: each module runs in its own folder (a venv's link kept, not resolved)
again=0
[ "${1:-}" = --again ] && { again=1; shift; }
[ $# -gt 0 ] || { echo "usage: scripts/mutation.sh [--again] MODULE... (e.g. src/sfmnn/world/geometry.py)" >&2; exit 2; }

# module -> the test files that exercise it (a module not listed here is refused: add it with its tests)
tests_for() {
  case "$1" in
    src/sfmnn/world/geometry.py) echo tests/test_geometry.py ;;
    src/sfmnn/experiments/metrics.py) echo tests/test_metrics.py ;;
    src/sfmnn/predict/state_estimate.py) echo tests/test_state_estimate.py ;;
    src/sfmnn/world/neighbours.py) echo tests/test_neighbours.py ;;
    src/sfmnn/experiments/trajnet.py) echo tests/test_trajnet.py ;;
    src/sfmnn/learn/gpb1.py) echo tests/test_gpb1.py ;;
    # without test_evaluate_trajnet_command: it runs three learned models (25 s a mutant) and checks nothing of the reader the others miss
    src/sfmnn/data/trajnet.py) echo tests/test_trajnet_files.py tests/test_trajnet.py --deselect tests/test_trajnet.py::test_evaluate_trajnet_command ;;
    src/sfmnn/data/eth_ucy.py) echo tests/test_eth_ucy.py ;;
    src/sfmnn/world/physics.py) echo tests/test_physics.py ;;
    src/sfmnn/world/social.py) echo tests/test_social.py ;;
    *) return 1 ;;
  esac
}

out=build/mutation
mkdir -p "$out"
for module in "$@"; do
  [ -f "$module" ] || { echo "mutation.sh: no module $module" >&2; exit 2; }
  tests="$(tests_for "$module")" || { echo "mutation.sh: no test files listed for $module: add it to tests_for in scripts/mutation.sh" >&2; exit 2; }
  name="$(basename "$module" .py)"
  work="$out/$name"
  start=$(date +%s)
  if [ $again = 1 ]; then
    [ -f "$work/results.txt" ] || { echo "mutation.sh: no earlier run of $module to run again" >&2; exit 2; }
    cp -r tests "$work/" && rm -f "$work/mutants/mutmut-stats.json"  # mutmut copies them on; which tests reach which function: anew
    again_names=$(grep -v ': killed$' "$work/results.txt" | sed 's/^ *//; s/:.*//')
    (cd "$work" && PYTHONPATH= "$python" -m mutmut run --max-children 1 $again_names > again.log 2>&1) \
      || { echo "mutation.sh: mutmut failed on $module, see $work/again.log" >&2; exit 1; }
  else
    rm -rf "$work" && mkdir -p "$work"
    cp -r src tests "$work"/
    # the project's pyproject.toml with mutmut's settings for this module appended (mutmut reads them from there)
    { cat pyproject.toml; echo; echo "[tool.mutmut]"
      echo "source_paths = [\"src\"]"
      echo "only_mutate = [\"$module\"]"
      printf 'pytest_add_cli_args_test_selection = [%s]\n' "$(printf '"%s", ' $tests | sed 's/, $//')"
      echo "pytest_add_cli_args = [\"-p\", \"no:cacheprovider\", \"-q\"]"
      # JAX's thread pools do not survive a fork: each mutant's tests run in a child forked from a server that has
      # imported jax and every sfmnn module but computed nothing (no test module: some build arrays when imported)
      echo "process_isolation = \"forkserver\""
      echo "forkserver_warmup = \"import\""
      echo "preload_modules_file = \"preload.txt\""
    } > "$work/pyproject.toml"
    { printf '%s\n' jax jax.numpy numpy pytest hypothesis
      (cd src && find sfmnn -name '*.py' ! -name '__main__.py' | sed 's|/__init__.py$||; s|\.py$||; s|/|.|g' | sort)
    } > "$work/preload.txt"
    (cd "$work" && PYTHONPATH= "$python" -m mutmut run --max-children 1 > run.log 2>&1) || { echo "mutation.sh: mutmut failed on $module, see $work/run.log" >&2; exit 1; }
  fi
  minutes=$(( ($(date +%s) - start + 30) / 60 ))
  (cd "$work" && "$python" -m mutmut results --all true) > "$work/results.txt"
  total=$(grep -c ': ' "$work/results.txt" || true)
  killed=$(grep -c ': killed$' "$work/results.txt" || true)
  { echo "# $module: $((total - killed)) of $total mutants not killed by $tests"
    grep -v ': killed$' "$work/results.txt" | sed 's/^ *//; s/:.*//' | while read -r m; do
      [ -n "$m" ] && (cd "$work" && "$python" -m mutmut show "$m"); echo
    done
  } > "$out/$name.survivors.txt"
  echo "$module: $total mutants$([ $again = 1 ] && echo ' (again)'), $killed killed, $((total - killed)) not killed, ${minutes} min ($tests)" | tee -a "$out/scores.txt"
done
