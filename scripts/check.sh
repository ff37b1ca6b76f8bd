#!/usr/bin/env bash
# Every test and check of the repository. Installs what it needs by itself.
# Usage: bash scripts/check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
# A full check builds everything once: incremental caches would only add
# gigabytes of target/ (and a clean CI clone never reuses them).
export CARGO_INCREMENTAL=0

echo "== Python environment (.venv)"
bash scripts/venv.sh
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== pm-core on a microcontroller: no std/alloc, cross-builds, firmware lints, QEMU (before cargo test, which runs the firmware)"
bash scripts/check-no-std.sh
echo "== Debian tools the tests use (tshark)"
bash scripts/tools.sh
echo "== cargo test"
cargo test --workspace --locked
echo "== the allocation counter sees the loop thread (test-only feature alloc-probe)"
cargo test -p pm-daemon --features alloc-probe --test alloc_counter --locked
echo "== cargo doc (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked --quiet
echo "== Python package: pip install . (maturin builds crates/pm-py), stubtest, pytest"
.venv/bin/pip install --quiet --disable-pip-version-check .
.venv/bin/python -m mypy.stubtest pmech
.venv/bin/python -m pytest python/tests -q
echo "all checks passed"
