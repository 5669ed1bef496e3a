#!/usr/bin/env bash
# The vcan test suite (every `vcan_*` test of the workspace plus candump/cansend checks) on real
# vcan: natively where this kernel can create vcan, else in Debian's PREEMPT_RT kernel under
# QEMU (virtme-ng). Fails when anything fails, when the VM does not boot, and when zero vcan
# tests ran. scripts/test has already built everything, so only the test artifact list is
# rebuilt (a no-op). `scripts/test --quick` skips it, loudly.
set -uo pipefail
cd "$(dirname "$0")/../.."
if [ "${QUICK:-0}" = 1 ]; then
  echo "SKIPPED (--quick): the vcan suite did not run; run scripts/vcan-suite for it"
  exit 0
fi
# emulated guest timing: allow for a slow CI machine (a typical run takes 2-4 min)
export VCAN_SUITE_TIMEOUT=${VCAN_SUITE_TIMEOUT:-1200}
exec scripts/vcan-suite --no-build
