#!/usr/bin/env bash
# Every test of the project: formatting, lints, unit tests, integration tests (release build: the
# validation cases run at the resolutions their acceptance names), doc tests, then the Python client
# (installed with pip into a virtual environment under target/, its pytest suite run against the
# real `sph-cosim serve`, and FMPy driving the FMUs of `sph-cosim fmu`). Ends with one line
# "tests: N passed, M failed" totalled over every Rust test binary and pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
log=$(mktemp)
trap 'rm -f "$log"' EXIT

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (release, all targets, -D warnings)"
cargo clippy --release --all-targets -- -D warnings
echo "== benchmarks compile"
cargo bench --no-run --quiet
echo "== cargo build (release: the binary and the FMU library libsph_cosim_fmu.so that \`sph-cosim fmu\` packs)"
cargo build --release --workspace --quiet
echo "== cargo test (release: unit, integration, validation, doc tests)"
cargo test --release -- --nocapture 2>&1 | tee -a "$log"

passed=$(sed -n 's/^test result: .* \([0-9][0-9]*\) passed.*/\1/p' "$log" | awk '{s+=$1} END {print s+0}')
failed=$(sed -n 's/^test result: .* \([0-9][0-9]*\) failed.*/\1/p' "$log" | awk '{s+=$1} END {print s+0}')

echo "== Python client (pip install ./clients/python, stubs check, pytest against sph-cosim serve)"
venv=target/pyenv
python=${PYTHON:-python3}
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet "./clients/python[dev]"
"$venv/bin/python" clients/python/generate_stubs.py --check
pylog=$(mktemp)
trap 'rm -f "$log" "$pylog"' EXIT
set +e
(cd clients/python && SPH_COSIM_BIN="$PWD/../../target/release/sph-cosim" MPLBACKEND=Agg \
  "../../$venv/bin/python" -m pytest -p no:cacheprovider tests) 2>&1 | tee "$pylog"
set -e
summary=$(grep -E '^=*.* in [0-9.]+s' "$pylog" | tail -1 || true)
py_passed=$( (echo "$summary" | grep -Eo '[0-9]+ passed' || true) | awk '{print $1+0}')
py_failed=$( (echo "$summary" | grep -Eo '[0-9]+ (failed|error|errors)' || true) | awk '{s+=$1} END {print s+0}')
if [ -z "$py_passed" ] && [ "$py_failed" -eq 0 ]; then py_failed=1; fi
passed=$((passed + ${py_passed:-0}))
failed=$((failed + py_failed))
echo "tests: $passed passed, $failed failed"
test "$failed" -eq 0
