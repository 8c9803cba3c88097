#!/usr/bin/env bash
# Installs pendubotd on this host (run as root from the repository):
#   release build → /usr/local/bin/pendubotd
#   config/      → /etc/pendubot/   (existing files are kept: a lab's calibration survives)
#   unit         → /etc/systemd/system/pendubotd.service
#   udev rule    → /etc/udev/rules.d/ (the group pendubot may hold /dev/cpu_dma_latency)
#   user/group `pendubot`, log directory /var/log/pendubot, docs → /usr/local/share/doc/pendubot
# Idempotent: running it again rebuilds and reinstalls the binary and unit, and changes nothing
# else. --dry-run prints what it would do and does nothing.
set -euo pipefail

DRY=0
PREFIX=/usr/local
ETC=/etc/pendubot
LOGDIR=/var/log/pendubot
UNITDIR=/etc/systemd/system
for a in "$@"; do
  case "$a" in
    --dry-run) DRY=1 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "install.sh: unknown argument $a" >&2; exit 2 ;;
  esac
done

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
run() {
  if [ "$DRY" = 1 ]; then printf '[dry-run] %s\n' "$*"; else "$@"; fi
}

if [ "$DRY" = 0 ] && [ "$(id -u)" != 0 ]; then
  echo "install.sh: run as root (or with --dry-run)" >&2
  exit 1
fi

echo "== build (release)"
if [ "$DRY" = 1 ]; then
  echo "[dry-run] cargo build --release -p pendubotd (in $ROOT)"
else
  (cd "$ROOT" && cargo build --release --locked -p pendubotd)
fi

echo "== user and group pendubot"
if getent group pendubot >/dev/null; then echo "group pendubot exists"; else
  run groupadd --system pendubot
fi
if id pendubot >/dev/null 2>&1; then echo "user pendubot exists"; else
  run useradd --system --gid pendubot --no-create-home --home-dir /nonexistent \
    --shell /usr/sbin/nologin pendubot
fi
# The unit adds these groups for the boards' device nodes; create them if the distribution has not.
for g in dialout plugdev; do
  getent group "$g" >/dev/null || run groupadd --system "$g"
done

echo "== binary"
run install -D -m 0755 "$ROOT/target/release/pendubotd" "$PREFIX/bin/pendubotd"

echo "== configuration in $ETC (existing files kept)"
run install -d -m 0755 "$ETC" "$ETC/schedules"
while IFS= read -r -d '' f; do
  rel="${f#"$ROOT/config/"}"
  if [ -e "$ETC/$rel" ]; then
    echo "keep $ETC/$rel"
  else
    run install -D -m 0644 "$f" "$ETC/$rel"
  fi
done < <(find "$ROOT/config" -type f -name '*.toml' -print0)

echo "== log directory $LOGDIR"
run install -d -m 0750 -o pendubot -g pendubot "$LOGDIR"

echo "== udev rule: /dev/cpu_dma_latency for the group pendubot (rt.cpu_dma_latency_us)"
run install -D -m 0644 "$ROOT/systemd/60-pendubot-cpu-dma-latency.rules" \
  /etc/udev/rules.d/60-pendubot-cpu-dma-latency.rules
if command -v udevadm >/dev/null && [ -d /run/udev ]; then
  run udevadm control --reload
  run udevadm trigger --action=change --sysname-match=cpu_dma_latency
else
  echo "udev is not running here: the rule applies from the next boot"
fi

echo "== systemd unit"
run install -D -m 0644 "$ROOT/systemd/pendubotd.service" "$UNITDIR/pendubotd.service"
run install -D -m 0644 "$ROOT/docs/deployment.md" "$PREFIX/share/doc/pendubot/deployment.md"
if [ -d /run/systemd/system ]; then
  run systemctl daemon-reload
else
  echo "systemd is not running here: skipped daemon-reload"
fi

echo "== done. Next: scripts/check-host.sh, then systemctl enable --now pendubotd"
