#!/usr/bin/env bash
# Coverage-guided fuzzing (issue 12): the Rust targets of fuzz/ with
# cargo fuzz (libFuzzer; needs the nightly toolchain for its
# -Zsanitizer / sancov flags, so it is a separate cargo project outside
# the workspace), and the Python MCAP reader with atheris.
# Not part of CI: long runs, by hand.
#
#   bash scripts/fuzz.sh                 # every target, 10^6 executions each
#   RUNS=100000 bash scripts/fuzz.sh frames config
#
# Targets: frames config forward_kinematics controller_step distribution read_mcap.
# A crash is saved under fuzz/artifacts/<target>/; reproduce it with
#   cargo +nightly fuzz run <target> fuzz/artifacts/<target>/crash-...
# and turn it into a regression test before fixing it.
# Corpora live in fuzz/corpus/<target>/ (small; commit new interesting
# inputs after `cargo +nightly fuzz cmin <target>`).
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS="${RUNS:-1000000}"
TARGETS=("$@")
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=(frames config forward_kinematics controller_step distribution read_mcap)

if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi

for t in "${TARGETS[@]}"; do
    mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
    echo "== $t: $RUNS executions"
    if [ "$t" = read_mcap ]; then
        if [ ! -x fuzz/.venv/bin/python ]; then
            python3 -m venv fuzz/.venv
            fuzz/.venv/bin/pip install -q atheris mcap numpy
        fi
        # 12 KB holds the truncated seed recording; at 32 KB the reader ran
        # 40-100 executions/s, at 12 KB about 1,100 (10^6 in 15 minutes).
        fuzz/.venv/bin/python fuzz/python/read_mcap.py "fuzz/corpus/$t" \
            -runs="$RUNS" -max_len=12288 -artifact_prefix="fuzz/artifacts/$t/" 2>&1 | tail -n 3
    else
        # --sanitizer none: safe Rust, and the address sanitizer halves the rate.
        (cd fuzz && cargo +nightly fuzz run --sanitizer none "$t" "corpus/$t" -- \
            -runs="$RUNS" -max_len=4096 -artifact_prefix="artifacts/$t/" 2>&1 | tail -n 3)
    fi
done
