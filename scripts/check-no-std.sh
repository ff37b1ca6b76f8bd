#!/usr/bin/env bash
# pm-core must not pull in std or alloc. No embedded target can be installed
# here, so check the dependency graph instead: nalgebra without its `std`
# feature and no crate in pm-core's normal dependencies enabling one.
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
echo "pm-core: no std, no alloc"
