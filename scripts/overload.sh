#!/usr/bin/env bash
# Overload (issue 40): ten daemon runs at 10 kHz against the emulator, each
# beside two CPU hogs on this machine, with the shipped defaults of the
# following-error limit, the saturation watchdog and the drives' command
# timeout. Every run must either complete or stop on the following-error
# limit or the saturation watchdog; a run that ends any other way (a limb
# leaving its stroke shows as `rejected-frames`) fails the script. Prints
# each run's end, its missed commands and what tripped. Not part of CI
# (about 1 min); the suite's shorter check is
# crates/pm-daemon/tests/fault_plan.rs (a runaway drive, an injected stall).
#
#   bash scripts/overload.sh            # 10 runs of 2 s, 2 hogs
#   bash scripts/overload.sh 20 3 4     # 20 runs of 3 s, 4 hogs
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS="${1:-10}"
DURATION="${2:-2}"
HOGS="${3:-2}"
cargo build --release -p pm-daemon
EXE="${CARGO_TARGET_DIR:-target}/release/pm-daemon"
OUT=soak/overload
mkdir -p "$OUT"
failed=0
for run in $(seq 1 "$RUNS"); do
    hogs=()
    for _ in $(seq 1 "$HOGS"); do
        (while :; do :; done) &
        hogs+=($!)
    done
    set +e
    "$EXE" --rate 10000 --duration "$DURATION" --prefix "overload$$r$run" \
        --out "$OUT/run$run.mcap" > "$OUT/run$run.log" 2>&1
    code=$?
    set -e
    kill "${hogs[@]}" 2>/dev/null || true
    wait "${hogs[@]}" 2>/dev/null || true
    end=$(grep -oE "final state [a-z-]+ \([a-z-]+\)" "$OUT/run$run.log" || echo "no final state")
    reason=$(sed -nE 's/.*final state [a-z-]+ \(([a-z-]+)\).*/\1/p' "$OUT/run$run.log")
    missed=$(grep -oE "drives: commands.*" "$OUT/run$run.log" || true)
    trip=$(grep -oE "supervision: .*" "$OUT/run$run.log" || true)
    echo "run $run: exit $code, $end; $missed ${trip:+; $trip}"
    case "$reason" in
        completed | following-error | saturation) ;;
        *) failed=$((failed + 1)) ;;
    esac
done
if [ "$failed" -ne 0 ]; then
    echo "overload: $failed of $RUNS runs ended otherwise (logs in $OUT)"
    exit 1
fi
echo "overload: all $RUNS runs completed or stopped on the following-error limit or the saturation watchdog"
