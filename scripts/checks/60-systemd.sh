#!/usr/bin/env bash
# systemd units: `systemd-analyze verify` on every unit (ExecStart pointed at the freshly built
# release binaries, which must exist), and the sysusers/tmpfiles entries applied to a scratch root.
set -euo pipefail
cd "$(dirname "$0")/../.."
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
mkdir -p "$work/units"
for unit in systemd/*.service; do
  for bin in $(grep -oE '/usr/local/bin/[a-z0-9-]+' "$unit" | sort -u); do
    [ -x "target/release/$(basename "$bin")" ] || { echo "missing binary for $unit: target/release/$(basename "$bin") (run cargo build --release)"; exit 1; }
  done
  sed -E "s#/usr/local/bin/#$PWD/target/release/#g" "$unit" > "$work/units/$(basename "$unit")"
done
cp systemd/*.netdev systemd/*.network "$work/units/"
out=$(cd "$work/units" && SYSTEMD_LOG_LEVEL=notice systemd-analyze verify ./*.service 2>&1) || { echo "$out"; echo "systemd-analyze verify failed"; exit 1; }
[ -n "$out" ] && { echo "$out"; echo "systemd-analyze verify printed warnings"; exit 1; }
echo "systemd-analyze verify: $(ls systemd/*.service | wc -l) units ok"
# .netdev/.network: networkd's parser is not in systemd-analyze; check the keys we rely on.
grep -q '^Kind=vcan' systemd/80-vcan0.netdev
grep -q '^BitRate=' systemd/80-can0.network && grep -q '^RestartSec=' systemd/80-can0.network
# sysusers and tmpfiles into a scratch root
root="$work/root"; mkdir -p "$root/etc" "$root/usr/lib/sysusers.d" "$root/usr/lib/tmpfiles.d"
touch "$root/etc/passwd" "$root/etc/group" "$root/etc/shadow" "$root/etc/gshadow"
cp systemd/sysusers.d-pneuma.conf "$root/usr/lib/sysusers.d/pneuma.conf"
systemd-sysusers --root="$root"
grep -q '^pneuma:' "$root/etc/passwd" && grep -q '^pneuma:' "$root/etc/group"
cp systemd/tmpfiles.d-pneuma.conf "$root/usr/lib/tmpfiles.d/pneuma.conf"
systemd-tmpfiles --root="$root" --create
[ -d "$root/var/lib/pneuma" ] && [ -d "$root/etc/pneuma" ] && [ -d "$root/var/log/pneuma" ]
echo "sysusers and tmpfiles: ok"
