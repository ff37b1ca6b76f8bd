#!/usr/bin/env bash
# Builds the firmware for the Cortex-M4F and the Cortex-M7 and runs each
# under QEMU with -icount shift=0 (docs/embedded.md). Prints per core and
# controller the mean SysTick ticks per step and the instructions they are;
# the raw output lands in target/qemu-<core>.txt. The bit-for-bit comparison
# with the host is the root package's `cargo test --test embedded_qemu`.
set -euo pipefail
cd "$(dirname "$0")"
unset RUSTFLAGS CARGO_ENCODED_RUSTFLAGS CARGO_BUILD_RUSTFLAGS CARGO_TARGET_DIR CARGO_BUILD_TARGET_DIR
cargo build --release --locked --quiet
cargo build-m7 --locked --quiet
run() { # core machine cpu elf
  local out="target/qemu-$1.txt"
  timeout 300 qemu-system-arm -machine "$2" -cpu "$3" -nographic -monitor none \
    -serial none -semihosting-config enable=on,target=native -icount shift=0 \
    -kernel "$4" > "$out"
  awk -v core="$1" '
    $1 == "calibrate" { per = $2 / $3 }
    $1 == "step" { ticks[$2] += $8; n[$2]++ }
    $1 == "fault" { faults[$2]++ }
    END {
      for (c in n)
        printf "%s %-12s %d steps, %d faults, mean %.0f ticks = %.0f instructions per step\n",
          core, c, n[c], faults[c], ticks[c] / n[c], ticks[c] / n[c] * per
    }' "$out"
}
run cortex-m4f mps2-an386 cortex-m4 target/thumbv7em-none-eabihf/release/pm-core-embedded
run cortex-m7 mps2-an500 cortex-m7 target/cortex-m7/thumbv7em-none-eabihf/release/pm-core-embedded
