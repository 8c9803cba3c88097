#!/usr/bin/env bash
# The shipped unit's sandbox tested under a real systemd (issue 21, item 7): boots a minimal
# Debian (debootstrap) with systemd-nspawn, installs pendubot into it with
# `scripts/install.sh --no-build` as a new lab would, configures a Quanser card on the stand-in
# HIL library (crates/standin-hil), and checks the service: start and READY (systemctl start of
# a Type=notify unit returns once READY=1 came), STATUS, the watchdog pinged and, with the loop
# stopped by SIGSTOP, the watchdog killing and restarting it, the board lock in /run/pendubot,
# the Foxglove live view's WebSocket on 127.0.0.1:8765, `pendubot ctl status` and the control
# socket where this build has them, the stop (exit 0) and a complete log.
#   scripts/unit-sandbox.sh [--root DIR] [--unit FILE] [--no-build]
# --root: the container's file system (default /var/lib/machines/pendubot-unit; made with
# debootstrap from Debian's mirror the first time). --unit: test another unit file, e.g. the
# one before issue 21 (git show ac98d05:systemd/pendubotd.service > /tmp/old.service): its
# ProtectSystem=strict makes the board lock fail (exit 3). --no-build: use target/release as is.
# Needs root; installs debootstrap and systemd-container with apt-get if missing. The container
# has its own network namespace (--private-network): its 127.0.0.1:8765 is not the host's.
# Prints PASS/FAIL lines and the service's journal; exits 1 if any check failed.
set -euo pipefail

ROOTFS=/var/lib/machines/pendubot-unit
UNIT=
BUILD=1
while [ $# -gt 0 ]; do
  case "$1" in
    --root) ROOTFS="$2"; shift 2 ;;
    --unit) UNIT="$2"; shift 2 ;;
    --no-build) BUILD=0; shift ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) echo "unit-sandbox.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" = 0 ] || { echo "unit-sandbox.sh: run as root (debootstrap, systemd-nspawn)" >&2; exit 1; }
REPO="$(cd "$(dirname "$0")/.." && pwd)"

for tool in debootstrap:debootstrap systemd-nspawn:systemd-container; do
  command -v "${tool%%:*}" >/dev/null || DEBIAN_FRONTEND=noninteractive apt-get install -y "${tool#*:}"
done

if [ "$BUILD" = 1 ]; then
  (cd "$REPO" && nice -n 19 cargo build --release -p pendubotd -p pendubot -p pendubot-standin-hil)
fi
for f in pendubotd pendubot libhil.so; do
  [ -e "$REPO/target/release/$f" ] || { echo "unit-sandbox.sh: $REPO/target/release/$f is missing (build first)" >&2; exit 1; }
done

if [ ! -x "$ROOTFS/lib/systemd/systemd" ]; then
  echo "== debootstrap a minimal Debian into $ROOTFS"
  mkdir -p "$(dirname "$ROOTFS")"
  debootstrap --variant=minbase --include=systemd,systemd-sysv,dbus,procps \
    bookworm "$ROOTFS" http://deb.debian.org/debian
fi

echo "== the repository's files into $ROOTFS/opt/pendubot-src"
SRC="$ROOTFS/opt/pendubot-src"
rm -rf "$SRC" "$ROOTFS/etc/pendubot" "$ROOTFS/var/log/pendubot"
mkdir -p "$SRC/target/release"
cp -r "$REPO/scripts" "$REPO/config" "$REPO/systemd" "$REPO/docs" "$SRC/"
cp "$REPO/target/release/pendubotd" "$REPO/target/release/pendubot" "$REPO/target/release/libhil.so" "$SRC/target/release/"
if [ -n "$UNIT" ]; then cp "$UNIT" "$SRC/systemd/pendubotd.service"; fi

# The board: a Quanser card on the stand-in HIL library.
cat > "$ROOTFS/opt/board.toml" <<'EOF'
kind = "quanser-hil"

[board.quanser_hil]
library = "/opt/pendubot-src/target/release/libhil.so"
card_type = "q8_usb"
card_id = "0"
watchdog_periods = 200
analog_channel = 0
enable_line = { channel = 0, active_high = true }

[board.joint1]
encoder_channel = 0
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = 32
counter_encoding = "twos_complement"

[board.joint2]
encoder_channel = 1
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = 32
counter_encoding = "twos_complement"

[board.motor]
torque_to_volts = 1.0
dac_range_v = 10.0
torque_limit_nm = 10.0
EOF

# What runs inside, once the container has booted.
cat > "$ROOTFS/opt/sandbox-test.sh" <<'EOF'
#!/bin/bash
set -u
exec > /root/sandbox-result.txt 2>&1
FAIL=0
pass() { echo "PASS $*"; }
fail() { echo "FAIL $*"; FAIL=1; }
check() { local what="$1"; shift; if "$@"; then pass "$what"; else fail "$what"; fi; }
show() { systemctl show -p "$1" --value pendubotd; }

echo "== install.sh --no-build"
cd /opt/pendubot-src && scripts/install.sh --no-build | sed 's/^/  /'
check "install.sh wrote an absolute log.dir" grep -q '^dir = "/var/log/pendubot"' /etc/pendubot/pendubot.toml
check "install.sh installed pendubot and the Foxglove layout" test -x /usr/local/bin/pendubot -a -s /usr/local/share/pendubot/foxglove/pendubot.json
sed -i '/^kind = "sim"/{
r /opt/board.toml
d
}' /etc/pendubot/pendubot.toml
# This VM's stalls (docs/performance.md, soak): a 20 ms gap would stop the service on a fault.
sed -i '/^\[rt\]/a max_gap_ms = 1000' /etc/pendubot/pendubot.toml
check "the configuration loads (pendubotd --duration 0)" /usr/local/bin/pendubotd --config /etc/pendubot/pendubot.toml --duration 0 --log-dir /tmp

finish() {
  echo "== lock directories"
  ls -la /run/lock /run/pendubot 2>&1 | sed 's/^/  /'
  echo "== journal"
  journalctl -b -u pendubotd --no-pager -o cat | tail -n 60 | sed 's/^/  /'
  check "no live view failure in the journal" bash -c "! journalctl -b -u pendubotd -o cat | grep -qi 'live view.*\\(cannot\\|fail\\|denied\\)'"
  echo "RESULT $([ $FAIL = 0 ] && echo PASS || echo FAIL)"
  systemctl poweroff
  exit 0
}

echo "== start"
if systemctl start pendubotd; then pass "start: READY=1 (systemctl start returned, Type=notify)"; else fail "start (exit $(show ExecMainStatus))"; finish; fi
sleep 3
check "active after 3 s" test "$(show ActiveState)" = active
STATUS=$(show StatusText); echo "  STATUS: $STATUS"
check "STATUS sent" test -n "$STATUS"
W1=$(show WatchdogTimestampMonotonic); sleep 2; W2=$(show WatchdogTimestampMonotonic)
echo "  watchdog pinged at $W1 then $W2 (µs, monotonic)"
check "watchdog pinged while the loop runs" test "${W2:-0}" -gt "${W1:-0}"
ls -l /run/pendubot/ | sed 's/^/  /'
check "board lock in /run/pendubot" compgen -G '/run/pendubot/pendubotd-quanser-hil-*.lock'
REPLY=$(timeout 5 bash -c 'exec 3<>/dev/tcp/127.0.0.1/8765 || exit 1
  printf "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n" >&3
  head -n1 <&3' 2>&1 | tr -d '\r')
echo "  live view answered: $REPLY"
check "live view: WebSocket upgrade on 127.0.0.1:8765" grep -q " 101 " <<<"$REPLY"
if /usr/local/bin/pendubot ctl --help >/dev/null 2>&1; then
  check "control socket /run/pendubot/control.sock" test -S /run/pendubot/control.sock
  CTL=$(runuser -u pendubot -- /usr/local/bin/pendubot ctl status 2>&1); echo "$CTL" | sed 's/^/  /'
  check "pendubot ctl status" test -n "$CTL"
else
  echo "SKIP pendubot ctl: not in this build"
fi

echo "== watchdog: the loop stopped (SIGSTOP) is killed and restarted"
PID=$(show MainPID)
if [ "${PID:-0}" -le 1 ]; then fail "no main pid to stop"; finish; fi
kill -STOP "$PID"
for i in $(seq 1 40); do sleep 1; [ "$(show NRestarts)" != 0 ] && [ "$(show ActiveState)" = active ] && break; done
echo "  after ${i} s: NRestarts $(show NRestarts), state $(show ActiveState), main pid $(show MainPID) (was $PID)"
check "watchdog restarted the stalled service" test "$(show NRestarts)" != 0 -a "$(show MainPID)" != "$PID"
sleep 2

echo "== stop"
check "stop" systemctl stop pendubotd
echo "  Result $(show Result), ExecMainStatus $(show ExecMainStatus)"
check "exit 0 after SIGTERM" test "$(show ExecMainStatus)" = 0 -a "$(show Result)" = success
LAST=$(ls /var/log/pendubot/*.mcap | sort | tail -n1)
/usr/local/bin/pendubot log info /var/log/pendubot 2>&1 | sed 's/^/  /'
check "the last run's log is complete" bash -c "/usr/local/bin/pendubot log info '$LAST' | grep -q 'file: complete'"
finish
EOF
chmod +x "$ROOTFS/opt/sandbox-test.sh"
cat > "$ROOTFS/etc/systemd/system/pendubot-sandbox-test.service" <<'EOF'
[Unit]
Description=pendubot unit sandbox test
After=multi-user.target
[Service]
Type=oneshot
ExecStart=/opt/sandbox-test.sh
TimeoutStartSec=300
[Install]
WantedBy=multi-user.target
EOF
mkdir -p "$ROOTFS/etc/systemd/system/multi-user.target.wants"
ln -sf /etc/systemd/system/pendubot-sandbox-test.service \
  "$ROOTFS/etc/systemd/system/multi-user.target.wants/pendubot-sandbox-test.service"
rm -f "$ROOTFS/root/sandbox-result.txt"

echo "== boot the container (systemd-nspawn --boot)"
# CAP_SYS_NICE and CAP_IPC_LOCK as on a host (the unit's AmbientCapabilities).
timeout 400 systemd-nspawn -q -D "$ROOTFS" --boot --register=no --keep-unit --private-network \
  --capability=CAP_SYS_NICE,CAP_IPC_LOCK --console=pipe >/dev/null 2>&1 || true
if [ ! -s "$ROOTFS/root/sandbox-result.txt" ]; then
  echo "unit-sandbox.sh: the container left no result (did systemd boot? try: systemd-nspawn -D $ROOTFS --boot)" >&2
  exit 1
fi
cat "$ROOTFS/root/sandbox-result.txt"
grep -q '^RESULT PASS' "$ROOTFS/root/sandbox-result.txt"
