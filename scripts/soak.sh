#!/usr/bin/env bash
# Soak (issue 12): the daemon at 1 kHz against the emulator for a long
# run, with resident memory sampled every 10 s, then the loop statistics
# per minute, the allocation count of the loop thread, and the recording's
# size and read-back. Not part of CI.
#
#   bash scripts/soak.sh            # 30 minutes (1800 s)
#   bash scripts/soak.sh 180        # 3 minutes
#
# Output in soak/ (ignored by git): daemon.log, rss.tsv, soak.mcap, and
# the report on stdout.
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION="${1:-1800}"
OUT=soak
mkdir -p "$OUT"
cargo build --release -p pm-daemon
EXE="${CARGO_TARGET_DIR:-target}/release/pm-daemon"
PY=python3
[ -x .venv/bin/python ] && PY=.venv/bin/python
[ -x fuzz/.venv/bin/python ] && PY=fuzz/.venv/bin/python
"$PY" -c "import mcap" 2>/dev/null || { echo "needs the mcap package (bash scripts/venv.sh)"; exit 1; }

cat > "$OUT/soak.toml" <<TOML
[run]
duration_s = $DURATION
rate_hz = 1000
[services]
prefix = "soak$$"
[realtime]
lock_memory = true
fifo_priority = 80
TOML
"$EXE" --config "$OUT/soak.toml" --out "$OUT/soak.mcap" > "$OUT/daemon.log" 2>&1 &
PID=$!
printf 't_s\trss_kb\n' > "$OUT/rss.tsv"
START=$(date +%s)
while kill -0 "$PID" 2>/dev/null; do
    RSS=$(awk '/VmRSS/ {print $2}' "/proc/$PID/status" 2>/dev/null || true)
    [ -n "$RSS" ] && printf '%s\t%s\n' "$(( $(date +%s) - START ))" "$RSS" >> "$OUT/rss.tsv"
    sleep 10
done
set +e
wait "$PID"
CODE=$?
set -e
echo "daemon exit code: $CODE"
grep -E "final state|allocations in the loop|overruns|jitter|recording:" "$OUT/daemon.log" || true
"$PY" - "$OUT" <<'PYEOF'
import json, os, sys
from collections import defaultdict
from mcap.reader import make_reader, NonSeekingReader
out = sys.argv[1]
rss = [l.split("\t") for l in open(f"{out}/rss.tsv").read().split("\n")[1:] if l]
if rss:
    print(f"resident memory: start {rss[0][1]} kB (t={rss[0][0]} s), "
          f"end {rss[-1][1]} kB (t={rss[-1][0]} s), max {max(int(r[1]) for r in rss)} kB")
path = f"{out}/soak.mcap"
print(f"recording: {os.path.getsize(path)/1e6:.1f} MB")
counts = defaultdict(int)
minute = defaultdict(lambda: [0, 0, 0, 0])  # cycles, max |jitter|, jitter>100us, overruns (cumulative max)
with open(path, "rb") as f:
    try:
        it = make_reader(f).iter_messages(log_time_order=False)
        msgs = list(it)
    except Exception as e:
        print(f"summary unreadable ({e}); reading front to back")
        f.seek(0)
        msgs = list(NonSeekingReader(f, validate_crcs=False).iter_messages())
    for _s, ch, m in msgs:
        counts[ch.topic] += 1
        if ch.topic == "/loop":
            d = json.loads(m.data)
            k = int(d["t"] // 60)
            row = minute[k]
            row[0] += 1
            j = abs(d["jitter_ns"])
            row[1] = max(row[1], j)
            row[2] += j > 100_000
            row[3] = max(row[3], d["overruns"])
print("read back: " + ", ".join(f"{t} {n}" for t, n in sorted(counts.items())))
print("minute  cycles  max|jitter| (us)  jitter>100us  overruns in minute")
prev = 0
for k in sorted(minute):
    c, j, big, ov = minute[k]
    print(f"{k:6d}  {c:6d}  {j/1e3:16.0f}  {big:12d}  {ov - prev:8d}")
    prev = ov
PYEOF
