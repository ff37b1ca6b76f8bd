#!/usr/bin/env bash
# Debian tools the test suite uses beyond the toolchains, installed with
# apt-get (as root, or through sudo where it needs no password) when
# missing:
#   tshark  crates/pm-ethercat/tests/gateway.rs decodes the gateway's
#           pcapng capture with Wireshark's EtherCAT dissector
# A tool that cannot be had fails this script under CI=true (the test
# would fail too); elsewhere it is reported and the test skips.
set -euo pipefail
as_root=""
[ "$(id -u)" = 0 ] || { sudo -n true 2> /dev/null && as_root="sudo -n"; }
for tool in tshark; do
  command -v "$tool" > /dev/null && continue
  if command -v apt-get > /dev/null && { [ "$(id -u)" = 0 ] || [ -n "$as_root" ]; }; then
    echo "installing $tool (apt-get)"
    log=$(mktemp)
    export DEBIAN_FRONTEND=noninteractive
    { $as_root apt-get install -y --no-install-recommends "$tool" \
      || { $as_root apt-get update && $as_root apt-get install -y --no-install-recommends "$tool"; }; } \
      > "$log" 2>&1 || { echo "apt-get could not install $tool:"; tail -n 5 "$log"; }
  fi
  if ! command -v "$tool" > /dev/null; then
    if [ "${CI:-}" = true ]; then
      echo "tools: $tool is missing and CI=true requires it" >&2
      exit 1
    fi
    echo "tools: $tool is missing: the tests that need it skip"
  fi
done
echo "tools: tshark $(tshark --version 2> /dev/null | head -n 1 | awk '{print $3}')"
