#!/usr/bin/env bash
# The timing budget built for this machine's CPU (issue 23): the same
# criterion benches with `-C target-cpu=native`, in a target directory of
# their own (target/native), so the default build, the wheel and CI never
# get it (a binary built so may not run on another CPU). Arguments go to
# criterion (a name filter, as for `cargo bench`). docs/timing.md#native-build
#
#   bash scripts/bench-native.sh 'full step|Exact forward dynamics|paper scenario'
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/native}"
export RUSTFLAGS="${RUSTFLAGS:-} -C target-cpu=native"
cargo bench --bench timing_budget --locked -- "$@"
