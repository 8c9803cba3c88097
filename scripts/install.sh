#!/usr/bin/env bash
# Installs pendubotd on this host (run as root from the repository):
#   release build → /usr/local/bin/pendubotd and /usr/local/bin/pendubot (the CLI: ctl, log, …)
#   config/      → /etc/pendubot/   (existing files are kept: a lab's calibration survives);
#                  a new pendubot.toml gets the absolute log.dir = "/var/log/pendubot"
#   Foxglove layout → /usr/local/share/pendubot/foxglove/pendubot.json
#   unit         → /etc/systemd/system/pendubotd.service
#   udev rule    → /etc/udev/rules.d/ (the group pendubot may hold /dev/cpu_dma_latency)
#   user/group `pendubot`, log directory /var/log/pendubot, docs → /usr/local/share/doc/pendubot
# Idempotent: running it again rebuilds and reinstalls the binary and unit, and changes nothing
# else. --dry-run prints what it would do and does nothing; --no-build installs the binaries
# already in target/release (scripts/unit-sandbox.sh installs so into a container).
set -euo pipefail

DRY=0
BUILD=1
PREFIX=/usr/local
ETC=/etc/pendubot
LOGDIR=/var/log/pendubot
UNITDIR=/etc/systemd/system
for a in "$@"; do
  case "$a" in
    --dry-run) DRY=1 ;;
    --no-build) BUILD=0 ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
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
if [ "$BUILD" = 0 ]; then
  for b in pendubotd pendubot; do
    [ -x "$ROOT/target/release/$b" ] || { echo "install.sh: --no-build, but $ROOT/target/release/$b is missing" >&2; exit 1; }
  done
  echo "--no-build: installing the binaries in $ROOT/target/release"
elif [ "$DRY" = 1 ]; then
  echo "[dry-run] cargo build --release -p pendubotd -p pendubot (in $ROOT)"
else
  (cd "$ROOT" && cargo build --release --locked -p pendubotd -p pendubot)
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

echo "== binaries"
run install -D -m 0755 "$ROOT/target/release/pendubotd" "$PREFIX/bin/pendubotd"
run install -D -m 0755 "$ROOT/target/release/pendubot" "$PREFIX/bin/pendubot"

echo "== configuration in $ETC (existing files kept)"
MAIN_EXISTED=0
if [ -e "$ETC/pendubot.toml" ]; then MAIN_EXISTED=1; fi
run install -d -m 0755 "$ETC" "$ETC/schedules"
while IFS= read -r -d '' f; do
  rel="${f#"$ROOT/config/"}"
  if [ -e "$ETC/$rel" ]; then
    echo "keep $ETC/$rel"
  else
    run install -D -m 0644 "$f" "$ETC/$rel"
  fi
done < <(find "$ROOT/config" -type f -name '*.toml' -print0)
# log.dir is relative to the file (../logs: /etc/logs for /etc/pendubot/pendubot.toml), so a
# by-hand run of the installed configuration would log into /etc. The unit passes --log-dir; a
# new pendubot.toml gets the same directory written in, an existing one is only checked.
if [ "$MAIN_EXISTED" = 0 ]; then
  run sed -i "/^\[log\]/,/^\[/ s|^dir = \"[^\"]*\"|dir = \"$LOGDIR\"|" "$ETC/pendubot.toml"
  if [ "$DRY" = 0 ] && ! grep -q "^dir = \"$LOGDIR\"" "$ETC/pendubot.toml"; then
    echo "install.sh: could not set log.dir in $ETC/pendubot.toml; set dir = \"$LOGDIR\" in its [log] table" >&2
    exit 1
  fi
  echo "log.dir = \"$LOGDIR\" in $ETC/pendubot.toml"
else
  CUR=$(sed -n '/^\[log\]/,/^\[/ s/^dir = "\([^"]*\)".*/\1/p' "$ETC/pendubot.toml" | head -n1)
  case "$CUR" in
    /*) echo "log.dir = \"$CUR\" in $ETC/pendubot.toml (absolute): kept" ;;
    *) echo "WARNING: $ETC/pendubot.toml: log.dir = \"${CUR:-../logs}\" is relative to $ETC (a by-hand run logs there); set dir = \"$LOGDIR\" in its [log] table" ;;
  esac
fi

echo "== Foxglove layout"
run install -D -m 0644 "$ROOT/docs/foxglove/pendubot.json" "$PREFIX/share/pendubot/foxglove/pendubot.json"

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

echo "== done. Next:"
echo "  1. configure the rig in $ETC/pendubot.toml: [board] (kind, card, the calibration of"
echo "     pendubot board calibrate), [rt] require_realtime = true, [safety] (docs/deployment.md, 3. Configure);"
echo "     check it: pendubotd --config $ETC/pendubot.toml --duration 0 --log-dir /tmp"
echo "  2. scripts/check-host.sh"
echo "  3. systemctl enable --now pendubotd; pendubot ctl status (a member of the group pendubot);"
echo "     Foxglove: open ws://127.0.0.1:8765 with the layout $PREFIX/share/pendubot/foxglove/pendubot.json"
