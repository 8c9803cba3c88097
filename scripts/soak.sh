#!/usr/bin/env bash
# Soak test, not a unit test: runs pendubotd on the simulated board for N minutes with random
# knocks (torque pulses on either joint, the hybrid controller must catch the pendubot again),
# then reports RSS at the start and the end, drops, overruns, skipped periods, mode changes,
# the log's size and bytes per sample, and whether the log reads back complete (every file of
# it: the daemon starts a new one every log.rotate_s).
#   scripts/soak.sh [--minutes N] [--knock-every S] [--seed K] [--rotate-s S] [--set KEY=VALUE]... [--no-build]
# --rotate-s S (issue 21): a new file every S s of run time (log.rotate_s), and RSS is judged
# from S s on (after the first rotation) against 256 KiB instead of from 10 s against 1 MiB.
# The planner is on as configured (planner.enabled = true by default).
# Builds pendubotd and pendubot (release) unless --no-build, and copies both binaries into its
# work directory first, so rebuilding the checkout during a soak does not disturb it.
# SCHED_FIFO and mlockall need root (or CAP_SYS_NICE, CAP_IPC_LOCK); without them the daemon
# runs degraded (rt.require_realtime = false) and says so. Exits 1 if any acceptance figure
# fails: drops > 0, RSS growth > 1 MiB, the log not complete, or the daemon not exiting 0.
set -euo pipefail

MINUTES=60
KNOCK_EVERY=20
SEED=1
ROTATE_S=
BUILD=1
SETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --minutes) MINUTES="$2"; shift 2 ;;
    --knock-every) KNOCK_EVERY="$2"; shift 2 ;;
    --seed) SEED="$2"; shift 2 ;;
    --rotate-s) ROTATE_S="$2"; SETS+=(--set "log.rotate_s=$2"); shift 2 ;;
    --set) SETS+=(--set "$2"); shift 2 ;;
    --no-build) BUILD=0; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "soak.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d /tmp/pendubot-soak.XXXXXX)"
echo "== work directory $WORK (kept: the log and the daemon's stderr)"

if [ "$BUILD" = 1 ]; then
  echo "== building pendubotd and pendubot (release)"
  (cd "$ROOT" && cargo build --release -q -p pendubotd -p pendubot)
fi
cp "$ROOT/target/release/pendubotd" "$ROOT/target/release/pendubot" "$WORK/"
cp -r "$ROOT/config" "$WORK/config"
mkdir -p "$WORK/logs"

SECONDS_TOTAL=$((MINUTES * 60))
# Knocks: every KNOCK_EVERY s (±25 %), joint 1 or 2, 0.5..2.5 N·m either way, 20..150 ms.
mapfile -t KNOCKS < <(awk -v seed="$SEED" -v every="$KNOCK_EVERY" -v total="$SECONDS_TOTAL" 'BEGIN {
  srand(seed); t = 10;
  while (t < total - 10) {
    joint = (rand() < 0.5) ? 1 : 2;
    torque = (0.5 + 2 * rand()) * ((rand() < 0.5) ? -1 : 1);
    dur = 0.02 + 0.13 * rand();
    printf "--disturb\n%.3f:%d:%.3f:%.3f\n", t, joint, torque, dur;
    t += every * (0.75 + 0.5 * rand());
  }
}')
echo "== machine"
echo "cpu:    $(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -n1), $(nproc) cpus, $(awk '/MemTotal/ {printf "%.0f GiB", $2/1048576}' /proc/meminfo)"
echo "kernel: $(uname -r); PREEMPT_RT: $(uname -v | grep -q PREEMPT_RT && echo yes || echo no); load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== soak: ${MINUTES} min, $(( ${#KNOCKS[@]} / 2 )) knocks, seed $SEED ${SETS[*]:-}"

rss_kib() { awk '/^VmRSS:/ {print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }

"$WORK/pendubotd" --config "$WORK/config/pendubot.toml" --log-dir "$WORK/logs" \
  --set daemon.start=armed --set "daemon.socket=$WORK/control.sock" \
  --duration "$SECONDS_TOTAL" "${SETS[@]}" "${KNOCKS[@]}" 2>"$WORK/pendubotd.stderr" &
PID=$!
# RSS is judged from BASE_AT s on: 10 s, or the first rotation with --rotate-s.
BASE_AT=10
LIMIT_KIB=1024
if [ -n "$ROTATE_S" ]; then BASE_AT=$ROTATE_S; LIMIT_KIB=256; fi
sleep 10
RSS_10=$(rss_kib "$PID")
echo "rss after 10 s: ${RSS_10} KiB"
RSS_START=$RSS_10
RSS_END=$RSS_START
RSS_MAX=$RSS_START
ELAPSED=10
while kill -0 "$PID" 2>/dev/null; do
  sleep 5
  ELAPSED=$((ELAPSED + 5))
  r=$(rss_kib "$PID")
  if [ "$ELAPSED" = "$BASE_AT" ] && [ "${r:-0}" -gt 0 ]; then
    RSS_START=$r; RSS_MAX=$r
    echo "rss after ${BASE_AT} s (the base): ${r} KiB"
  fi
  if [ "${r:-0}" -gt 0 ]; then
    RSS_END=$r
    [ "$r" -gt "$RSS_MAX" ] && RSS_MAX=$r
  fi
  if [ $((ELAPSED % 300)) = 0 ]; then
    echo "  ${ELAPSED} s: rss ${r} KiB; $(grep -c 'deadlines missed' "$WORK/pendubotd.stderr" || true) warnings so far"
  fi
done
set +e
wait "$PID"
RC=$?
set -e

# The run's files in order: the first, then its rotated parts (log.rotate_s).
mapfile -t LOGS < <(ls "$WORK"/logs/*.mcap | sort)
STOPPED=$(grep 'loop stopped' "$WORK/pendubotd.stderr" | tail -n1 || true)
field() { echo "$STOPPED" | sed -n "s/.* $1=\([0-9]*\).*/\1/p"; }
SIZE=0; STATES=0; MODES=0; MISSING=0; COMPLETE=0; FILE_LINE=
for LOG in "${LOGS[@]}"; do
  INFO=$("$WORK/pendubot" log info "$LOG" 2>&1 || true)
  SIZE=$((SIZE + $(stat -c %s "$LOG")))
  STATES=$((STATES + $(echo "$INFO" | sed -n 's|^ *\(/pendubot/state\) *\([0-9]*\)$|\2|p' | head -n1 | grep . || echo 0)))
  MODES=$((MODES + $(echo "$INFO" | sed -n 's/^  mode changes: \([0-9]*\)/\1/p' | head -n1 | grep . || echo 0)))
  MISSING=$((MISSING + $(echo "$INFO" | sed -n 's/.*; \([0-9]*\) periods missing.*/\1/p' | head -n1 | grep . || echo 0)))
  LINE=$(echo "$INFO" | sed -n 's/^  file: //p')
  case "$LINE" in complete*) COMPLETE=$((COMPLETE + 1)) ;; *) FILE_LINE="$LOG: ${LINE:-not readable}" ;; esac
  UPRIGHT=$(echo "$INFO" | grep -E 'q +-?[0-9]+ -> +-3' | tail -n1 || true)
  if [ -n "$UPRIGHT" ]; then UPRIGHT_AT_END="$UPRIGHT"; fi
done
if [ -z "$FILE_LINE" ]; then FILE_LINE="complete (all ${#LOGS[@]} files: summary present)"; fi
LOG="${LOGS[0]} (+ $(( ${#LOGS[@]} - 1 )) rotated parts)"
GROWTH=$((RSS_END - RSS_START))

echo "== report"
echo "daemon exit code:        $RC"
echo "periods, cycles:         $(field periods), $(field cycles)"
echo "overruns:                $(field overruns)"
echo "skipped periods:         $(field skipped)"
echo "drops:                   $(field drops)"
echo "wake-up latency p99/max: $(field latency_p99_ns) / $(field latency_max_ns) ns"
echo "rss at 10 s:             ${RSS_10} KiB"
echo "rss at ${BASE_AT} s/end/max:    ${RSS_START} / ${RSS_END} / ${RSS_MAX} KiB (growth ${GROWTH} KiB, limit ${LIMIT_KIB} KiB)"
echo "mode changes:            ${MODES:-?}"
echo "log file:                $LOG"
echo "log size:                ${SIZE} bytes in ${#LOGS[@]} files, ${STATES:-0} states, $(awk -v s="$SIZE" -v n="${STATES:-0}" 'BEGIN { if (n > 0) printf "%.1f", s / n; else print "?" }') bytes per state"
echo "log reads back:          ${FILE_LINE}; ${COMPLETE} of ${#LOGS[@]} complete; ${MISSING:-?} periods missing from the state stream"
echo "last catch at A_u:       ${UPRIGHT_AT_END:-none}"
echo "faults and warnings:     $(grep -cE 'WARN|ERROR' "$WORK/pendubotd.stderr" || true) lines in $WORK/pendubotd.stderr"

FAIL=0
[ "$RC" = 0 ] || { echo "FAIL: pendubotd exited $RC"; FAIL=1; }
[ "$(field drops)" = 0 ] || { echo "FAIL: drops"; FAIL=1; }
[ "$GROWTH" -le "$LIMIT_KIB" ] || { echo "FAIL: RSS grew by more than ${LIMIT_KIB} KiB after ${BASE_AT} s"; FAIL=1; }
[ "$COMPLETE" = "${#LOGS[@]}" ] || { echo "FAIL: the log is not complete: $FILE_LINE"; FAIL=1; }
[ "$FAIL" = 0 ] && echo "PASS"
exit "$FAIL"
