#!/usr/bin/env bash
# The whole chain on one machine, as root: pm-daemon --drives external ⇄
# iceoryx2 ⇄ pm-ethercat gateway ⇄ veth (a namespace) ⇄ pm-ethercat ring,
# the paper trajectory at 1 kHz on the realistic plant, next to the same
# daemon on its drive emulator (docs/gateway.md).
#
# Usage: sudo bash scripts/ethercat-chain.sh [DURATION_S] [fine]
#   DURATION_S  trajectory length (default 5; the RMS is over [1, T])
#   fine        drives with a 10× finer torque step (rated torque 0.127 N·m,
#               max 30000 ‰: 0.144 N per step instead of 1.44 N), the same
#               force range: the run without the torque quantisation
# Prints the daemon's tracking on both, the gateway's and the ring's exit
# lines. A run whose loop stalled (more than 4 feedback periods skipped
# per second of trajectory, at least 20) is reported and run again, at
# most 3 times; never silently passed.
set -euo pipefail
cd "$(dirname "$0")/.."
duration="${1:-5}"
fine="${2:-}"
cargo build --release -q -p pm-daemon -p pm-ethercat
bin="$(pwd)/target/release"
work="$(mktemp -d)"
ns="pmchain$$"
m="pcm$$"
r="pcr$$"
cleanup() {
    pkill -f "pm-ethercat .*--interface ($m|$r)" 2>/dev/null || true
    ip link del "$m" 2>/dev/null || true
    ip netns del "$ns" 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT
ip netns add "$ns"
ip link add "$m" type veth peer name "$r"
ip link set "$r" netns "$ns"
ip -n "$ns" link set "$r" up
ip link set "$m" up
sysctl -qw "net.ipv6.conf.$m.disable_ipv6=1"

drive_keys='screw_lead_m = 0.005
gear_ratio = 1.0
efficiency = 0.9
encoder_increments_per_rev = 1048576
zero_offset_m = 0.5
polarity = 1'
if [ "$fine" = fine ]; then
    torque='rated_torque_nm = 0.127
max_torque_permille = 30000'
else
    torque='rated_torque_nm = 1.27
max_torque_permille = 3000'
fi
printf '[drive]\n%s\n%s\n' "$torque" "$drive_keys" > "$work/ring.toml"
printf '[drive]\n%s\n%s\n' "$torque" "$drive_keys" > "$work/gateway.toml"
common='[drives]
preset = "realistic"
handshake_timeout_s = 60.0
%s
[realtime]
fifo_priority = 50
%s
'
# shellcheck disable=SC2059
printf "$common" "" "" > "$work/emulator.toml"
# shellcheck disable=SC2059
printf "$common" 'source = "external"' '[controller]
drive_delay_periods = 2' > "$work/chain.toml"

max_skipped=$(( duration * 4 > 20 ? duration * 4 : 20 ))
skipped() { sed -n 's/.*skipped feedback frames \([0-9]*\).*/\1/p' "$1"; }
tracking() { grep -A3 '^tracking' "$1" | sed -n '2,4p'; grep '^tool tip' "$1" || true; }

for attempt in 1 2 3; do
    (cd "$work" && "$bin/pm-daemon" --config emulator.toml --prefix "emu$$" \
        --duration "$duration" --no-record > emulator.out 2>&1) || true
    s="$(skipped "$work/emulator.out")"
    if [ "${s:-999}" -le "$max_skipped" ]; then break; fi
    echo "emulator run $attempt stalled ($s periods skipped): again"
done
echo "== the daemon on its drive emulator (realistic preset)"
tracking "$work/emulator.out"

for attempt in 1 2 3; do
    ip netns exec "$ns" "$bin/pm-ethercat" ring --interface "$r" --preset realistic \
        --config "$work/ring.toml" --fifo-priority 30 --max-duration 600 > "$work/ring.out" &
    ring=$!
    sleep 1
    "$bin/pm-ethercat" gateway --interface "$m" --prefix "chain$$" --config "$work/gateway.toml" \
        --fifo-priority 40 --max-duration 600 > "$work/gateway.out" &
    gateway=$!
    for _ in $(seq 1 300); do
        grep -q '^gateway: ready' "$work/gateway.out" 2>/dev/null && break
        sleep 0.1
    done
    (cd "$work" && "$bin/pm-daemon" --config chain.toml --prefix "chain$$" \
        --duration "$duration" --no-record > chain.out 2>&1) || true
    kill -TERM "$gateway" "$ring" 2>/dev/null || true
    wait "$gateway" "$ring" 2>/dev/null || true
    s="$(skipped "$work/chain.out")"
    if [ "${s:-999}" -le "$max_skipped" ]; then break; fi
    echo "chain run $attempt stalled ($s periods skipped): again"
done
echo "== the daemon over the gateway and the ring (drive_delay_periods = 2${fine:+, fine torque step})"
grep '^pm-daemon: final state\|allocations in the loop thread' "$work/chain.out"
tracking "$work/chain.out"
grep '^gateway: ready\|^gateway: exit' "$work/gateway.out"
grep '^ring: exit' "$work/ring.out"
