#!/usr/bin/env bash
# Chaos (issue 22): PLANS seeded random fault plans (default 200), seeds
# FIRST_SEED, FIRST_SEED + 1, … (default 1), each against the real daemon
# and emulator (2 s at 200 Hz), with the invariants of
# crates/pm-daemon/tests/chaos.rs checked on every run. Not part of CI.
#
#   bash scripts/chaos.sh              # 200 plans from seed 1
#   bash scripts/chaos.sh 500 1000     # 500 plans from seed 1000
#
# Prints one line per plan and the summary (faults by kind, outcomes by
# reason, the largest reaction in periods against its documented bound,
# the failed seeds with their plans); the whole log is in chaos/chaos.log
# (ignored by git). Exits non-zero if any plan violated an invariant.
# Replay one seed:
#   CHAOS_SEED=42 CHAOS_PLANS=1 cargo test -p pm-daemon --test chaos -- --ignored --nocapture
#
# The test profile (dependencies optimised, ours at opt-level 1 with debug
# assertions and overflow checks), not --release: a chaos run should trip
# an overflow, and the suite's build is reused.
set -euo pipefail
cd "$(dirname "$0")/.."
PLANS="${1:-200}"
FIRST_SEED="${2:-1}"
OUT=chaos
mkdir -p "$OUT"
cargo test -p pm-daemon --test chaos --no-run
set +e
CHAOS_PLANS="$PLANS" CHAOS_SEED="$FIRST_SEED" \
    cargo test -p pm-daemon --test chaos -- --ignored --nocapture --test-threads 1 \
    many_plans_hold_every_invariant 2>&1 | tee "$OUT/chaos.log" | grep --line-buffered '^chaos'
CODE=${PIPESTATUS[0]}
set -e
echo "chaos: exit $CODE (log: $OUT/chaos.log)"
exit "$CODE"
