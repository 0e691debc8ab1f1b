#!/usr/bin/env bash
# The whole test suite, on a fresh Debian machine as root: installs what is missing,
# then checks formatting and lints, and runs every test of the workspace. Tests that use
# UDP multicast create their own private network namespaces (they need root).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/deps.sh
# The Python venvs and npm packages (about 3 min on a fresh machine, mostly downloads)
# are installed while cargo compiles, and waited for before the first test runs.
mkdir -p target
( set -e; spine_rbd_venv; spine_npm_fox; spine_mcap_tools ) > target/deps-install.log 2>&1 &
installs=$!

export CARGO_TERM_COLOR=never
# CI builds from a clean clone: line tables are enough for every backtrace and panic
# location, and full debug info in spine's own crates made that build about 20 % slower
# (`cargo test --workspace --no-run` on 2 cores: 891 s with it, 732 s with line tables
# everywhere); incremental caches pay off only for repeated edits. Both can be
# overridden from the environment.
export CARGO_PROFILE_DEV_DEBUG="${CARGO_PROFILE_DEV_DEBUG:-line-tables-only}"
export CARGO_PROFILE_TEST_DEBUG="${CARGO_PROFILE_TEST_DEBUG:-line-tables-only}"
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "== cargo test (build)"
cargo test --workspace --no-run --quiet
echo "== test tools (pinocchio, mcap, @foxglove/ws-protocol, @mcap/core)"
if ! wait "$installs"; then
    cat target/deps-install.log >&2
    echo "spine: installing the test tools failed (log above: target/deps-install.log)" >&2
    exit 1
fi
cat target/deps-install.log
echo "== cargo test"
cargo test --workspace --no-fail-fast 2>&1 | tee target/test-output.txt
# summary line over all test binaries
awk '/^test result:/ {p+=$4; f+=$6; i+=$8} END {printf "spine tests: %d passed, %d failed, %d ignored\n", p, f, i}' target/test-output.txt
