#!/usr/bin/env bash
# pm-core on a microcontroller (docs/embedded.md).
# 1. pm-core must not pull in std or alloc: the dependency graph (nalgebra
#    without its `std` feature, no crate enabling one) and the source.
# 2. Cross-builds pm-core for thumbv7em-none-eabihf (Cortex-M4F/M7) and
#    thumbv8m.main-none-eabihf (Cortex-M33), adding each target with rustup
#    first.
# 3. The firmware of crates/pm-core/embedded: rustfmt and clippy, and
#    qemu-system-arm installed (apt-get, only if missing) for the root
#    package's tests/embedded_qemu.rs, which `cargo test` runs.
# A target or QEMU that cannot be had is reported; outside CI the check goes
# on without it (embedded_qemu.rs then skips, saying why); with CI=true it
# fails here, before `cargo test` (README, *Checks and what they need*).
set -euo pipefail
cd "$(dirname "$0")/.."

tree=$(cargo tree -p pm-core -e normal,features --locked --prefix none)
if echo "$tree" | grep -E '"(std|alloc)"' ; then
  echo "pm-core's dependency graph enables std or alloc (above)" >&2
  exit 1
fi
grep -q '^#!\[no_std\]' crates/pm-core/src/lib.rs
if grep -rnE '\bextern crate (std|alloc)\b|\buse (std|alloc)::' crates/pm-core/src; then
  echo "pm-core source uses std or alloc (above)" >&2
  exit 1
fi
echo "pm-core: no std, no alloc in its dependency graph or source"

# A tool that cannot be had: fatal under CI=true, reported otherwise.
unavailable() {
  if [ "${CI:-}" = true ]; then
    echo "check-no-std: $1, and CI=true requires it" >&2
    exit 1
  fi
  echo "check-no-std: $1; going on without it (CI=true would fail here)"
}

installed() {
  [ -n "$(ls "$(rustc --print target-libdir --target "$1" 2>/dev/null)"/libcore-* 2>/dev/null)" ]
}
firmware_target=""
for target in thumbv7em-none-eabihf thumbv8m.main-none-eabihf; do
  if ! installed "$target"; then
    rustup target add "$target" || true
  fi
  if installed "$target"; then
    cargo build -p pm-core --target "$target" --locked --quiet
    echo "pm-core: cross-built for $target"
    if [ "$target" = thumbv7em-none-eabihf ]; then firmware_target=yes; fi
  else
    unavailable "the $target target could not be installed (rustup target add $target); pm-core not cross-built for it"
  fi
done

if [ -n "$firmware_target" ]; then
  (
    cd crates/pm-core/embedded
    cargo fmt -- --check
    cargo clippy --locked --quiet -- -D warnings
  )
  echo "firmware (crates/pm-core/embedded): fmt and clippy clean"
fi

if ! command -v qemu-system-arm > /dev/null; then
  # As root, or through sudo where it needs no password (CI runners).
  as_root=""
  [ "$(id -u)" = 0 ] || { sudo -n true 2> /dev/null && as_root="sudo -n"; }
  if command -v apt-get > /dev/null && { [ "$(id -u)" = 0 ] || [ -n "$as_root" ]; }; then
    echo "installing qemu-system-arm (apt-get)"
    log=$(mktemp)
    { $as_root apt-get install -y --no-install-recommends qemu-system-arm \
      || { $as_root apt-get update && $as_root apt-get install -y --no-install-recommends qemu-system-arm; }; } \
      > "$log" 2>&1 \
      || { echo "apt-get could not install qemu-system-arm; its output ($log):"; tail -n 5 "$log"; }
  else
    echo "qemu-system-arm missing and no apt-get as root here: not installed"
  fi
fi
if command -v qemu-system-arm > /dev/null; then
  echo "qemu-system-arm: $(qemu-system-arm --version | head -n 1)"
else
  unavailable "qemu-system-arm is missing (tests/embedded_qemu.rs would not run the firmware)"
fi
