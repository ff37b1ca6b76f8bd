#!/usr/bin/env bash
# CPU starvation (issue 12): the daemon at 1 kHz against the emulator
# while stress-ng (Debian's package) loads every CPU, once at normal
# priority and once under SCHED_FIFO; prints the exit code, the stop
# reason and the overrun count of each. Not part of CI.
#
#   bash scripts/starve.sh            # 10 s runs, 4 CPU hogs per core
#   bash scripts/starve.sh 20 8
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION="${1:-10}"
HOGS="${2:-4}"
command -v stress-ng >/dev/null || apt-get install -y stress-ng
cargo build --release -p pm-daemon
EXE="${CARGO_TARGET_DIR:-target}/release/pm-daemon"
OUT=soak/starve
mkdir -p "$OUT"
for mode in normal fifo; do
    extra=""
    [ "$mode" = fifo ] && extra=$'[realtime]\nfifo_priority = 80'
    cat > "$OUT/$mode.toml" <<TOML
[run]
duration_s = $DURATION
rate_hz = 1000
[services]
prefix = "starve$$$mode"
[watchdog]
feedback_timeout_periods = 50
max_frame_age_periods = 50
[drives]
command_timeout_s = 0.1
$extra
TOML
    stress-ng --cpu $(( HOGS * $(nproc) )) --timeout $(( DURATION + 15 ))s --quiet &
    HOG=$!
    sleep 1
    set +e
    "$EXE" --config "$OUT/$mode.toml" --out "$OUT/$mode.mcap" > "$OUT/$mode.log" 2>&1
    CODE=$?
    set -e
    kill "$HOG" 2>/dev/null || true
    wait "$HOG" 2>/dev/null || true
    echo "== $mode priority: exit $CODE"
    grep -E "final state|overruns|jitter|allocations in the loop|drives: commands" "$OUT/$mode.log" || true
done
