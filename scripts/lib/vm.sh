# shellcheck shell=bash
# shellcheck disable=SC2034  # STACK_* and VM_* are set for the scripts that source this
# The VM that scripts/vcan-suite and scripts/systemd-vm-test boot: Debian's PREEMPT_RT kernel
# under QEMU through virtme-ng (`vng`). Sourced; each function returns non-zero instead of
# printing, so that every script keeps its own messages.
#
#   vm_kernel [PATH]   prints PATH (when given) or the newest /boot/vmlinuz-*-rt-amd64; fails
#                      when that is no file
#   vm_vng             vng on PATH: pip installs it into its scripts directory, which need not
#                      be on PATH (vng also runs virtme-run from there); fails without vng
#   vm_accel WANT_KVM  sets VM_KVM_FLAG and VM_GUEST_TIMING: "" and "real" when WANT_KVM is 1
#                      and /dev/kvm is writable, else --disable-kvm and "emulated" (QEMU TCG:
#                      software emulation is the default since nested KVM hangs on some hosts)

vm_kernel() {
  local kernel=${1:-}
  # shellcheck disable=SC2012  # the kernel file names have no odd characters
  [ -n "$kernel" ] || kernel=$(ls -1 /boot/vmlinuz-*-rt-amd64 2>/dev/null | sort -V | tail -1)
  [ -n "$kernel" ] && [ -f "$kernel" ] || return 1
  printf '%s\n' "$kernel"
}

vm_vng() {
  if ! command -v vng >/dev/null 2>&1; then
    local scripts_dir
    scripts_dir=$(python3 -c 'import sysconfig; print(sysconfig.get_path("scripts"))' 2>/dev/null)
    if [ -n "$scripts_dir" ] && [ -x "$scripts_dir/vng" ]; then export PATH="$scripts_dir:$PATH"; fi
  fi
  command -v vng >/dev/null 2>&1
}

vm_accel() {
  VM_KVM_FLAG=--disable-kvm VM_GUEST_TIMING=emulated
  if [ "${1:-0}" = 1 ] && [ -w /dev/kvm ]; then VM_KVM_FLAG="" VM_GUEST_TIMING=real; fi
}
