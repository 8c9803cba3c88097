#!/usr/bin/env bash
# Benchmark, not a test: counts the system calls of the daemon's loop thread (`pendubot-rt`).
# Runs pendubotd on the simulated board (the repository's configuration, MCAP logging and the
# live view as configured) for SECONDS + a few, attaches `strace -c` to the loop thread alone
# for SECONDS and prints the counts. In steady state the loop should make only its clock sleep
# (clock_nanosleep; clock_gettime is in the vDSO, so strace never sees it) and the board's own
# I/O (none on the sim board): no futex, no write, no mmap. strace stops the thread for a
# moment when it attaches and detaches, so the run allows a gap of up to 2 s between periods
# (rt.max_gap_ms = 2000) instead of faulting on it as a stall.
#   scripts/syscalls.sh [--seconds S] [--set KEY=VALUE]... [--no-build]
# Installs strace with apt-get if it is missing (needs root, as does attaching to the thread
# unless ptrace is allowed). Exits 1 if the loop thread made any futex call.
set -euo pipefail

SECS=10
BUILD=1
SETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) SECS="$2"; shift 2 ;;
    --set) SETS+=(--set "$2"); shift 2 ;;
    --no-build) BUILD=0; shift ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "syscalls.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck source=scripts/loop-thread.sh
. "$ROOT/scripts/loop-thread.sh"
WORK="$(mktemp -d /tmp/pendubot-syscalls.XXXXXX)"
PID=
cleanup() {
  if [ -n "$PID" ] && kill -0 "$PID" 2>/dev/null; then kill -TERM "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

if ! command -v strace >/dev/null; then
  echo "== installing strace"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq strace >/dev/null
fi
if [ "$BUILD" = 1 ]; then
  echo "== building pendubotd (release)"
  (cd "$ROOT" && cargo build --release -q -p pendubotd)
fi
cp "$ROOT/target/release/pendubotd" "$WORK/"
cp -r "$ROOT/config" "$WORK/config"
mkdir -p "$WORK/logs"

echo "== machine"
echo "cpu:    $(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -n1), $(nproc) cpus"
echo "kernel: $(uname -r); clocksource: $(cat /sys/devices/system/clocksource/clocksource0/current_clocksource 2>/dev/null || echo ?); load average: $(cut -d' ' -f1-3 /proc/loadavg)"

"$WORK/pendubotd" --config "$WORK/config/pendubot.toml" --log-dir "$WORK/logs" \
  --set daemon.start=armed --set "daemon.socket=$WORK/control.sock" \
  --duration $((SECS + 6)) --set rt.max_gap_ms=2000 --set rt.max_consecutive_overruns=100000 "${SETS[@]}" 2>"$WORK/pendubotd.stderr" &
PID=$!

# The loop thread, by name, once it runs; then a second of steady state before counting.
TID=$(loop_thread_of "$PID" "$WORK/pendubotd.stderr")
if [ -z "$TID" ]; then
  echo "syscalls.sh: no pendubot-rt thread in pid $PID" >&2
  cat "$WORK/pendubotd.stderr" >&2
  exit 1
fi
sleep 1
echo "== strace -c -p $TID (pendubot-rt of pid $PID, that thread alone) for ${SECS} s"
# strace prints its summary when interrupted. No -f: with -f, -p attaches every thread of the
# process, and the counts would be the logger's and the live view's too.
timeout -s INT "$SECS" strace -c -qq -o "$WORK/strace.txt" -p "$TID" || true
cat "$WORK/strace.txt"
set +e
wait "$PID"
RC=$?
PID=
set -e
echo "== pendubotd exit code $RC"
FUTEX=$(awk '$NF == "futex" { print $4 }' "$WORK/strace.txt")
FUTEX=${FUTEX:-0}
echo "futex calls from the loop thread: $FUTEX"
[ "$RC" = 0 ] || { echo "FAIL: pendubotd exited $RC"; cat "$WORK/pendubotd.stderr" >&2; exit 1; }
[ "$FUTEX" = 0 ] || { echo "FAIL: the loop thread made futex calls"; exit 1; }
echo "PASS"
