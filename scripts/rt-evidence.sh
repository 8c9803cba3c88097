#!/usr/bin/env bash
# Benchmark, not a test: the real-time claims of the daemon's loop thread, measured in one run.
# One pendubotd run on the simulated board (the repository's configuration, logging and the
# live view as configured, the planner thread on), then, on its loop thread (`pendubot-rt`):
#   1. `strace -c -p TID` for S seconds: the system calls (only clock_nanosleep is expected;
#      no futex, no write, no mmap);
#   2. `perf record -t TID` for S seconds, then `perf report`: where the loop's time goes, and
#      whether any allocator, lock or syscall-wrapper symbol appears among its samples;
#   3. cyclictest at the same priority on the other CPU during the perf stretch, so the
#      machine's own wake-up latency is known for the same minute.
#   scripts/rt-evidence.sh [--seconds S] [--set KEY=VALUE]... [--no-build]
# Needs root (SCHED_FIFO, ptrace, perf). Installs strace, linux-perf and rt-tests with apt-get if
# missing. Prints the machine, the three results and the daemon's own timing line.
set -euo pipefail

SECS=8
BUILD=1
SETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) SECS="$2"; shift 2 ;;
    --set) SETS+=(--set "$2"); shift 2 ;;
    --no-build) BUILD=0; shift ;;
    -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
    *) echo "rt-evidence.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck source=scripts/loop-thread.sh
. "$ROOT/scripts/loop-thread.sh"
WORK="$(mktemp -d /tmp/pendubot-rt-evidence.XXXXXX)"
PID=
cleanup() {
  if [ -n "$PID" ] && kill -0 "$PID" 2>/dev/null; then kill -TERM "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

need() { command -v "$1" >/dev/null || { echo "== installing $2"; apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$2" >/dev/null; }; }
need strace strace
need perf linux-perf
need cyclictest rt-tests
if [ "$BUILD" = 1 ]; then
  echo "== building pendubotd (release)"
  (cd "$ROOT" && cargo build --release -q -p pendubotd)
fi
cp "$ROOT/target/release/pendubotd" "$WORK/"
cp -r "$ROOT/config" "$WORK/config"
mkdir -p "$WORK/logs"

echo "== machine"
echo "cpu:    $(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -n1), $(nproc) cpus"
echo "kernel: $(uname -r); load average: $(cut -d' ' -f1-3 /proc/loadavg); $(date -u '+%F %T UTC')"

"$WORK/pendubotd" --config "$WORK/config/pendubot.toml" --log-dir "$WORK/logs" \
  --set daemon.start=armed --set "daemon.socket=$WORK/control.sock" \
  --duration $((2 * SECS + 8)) --set rt.max_gap_ms=2000 --set rt.max_consecutive_overruns=100000 --set rt.cpu=1 "${SETS[@]}" \
  2>"$WORK/pendubotd.stderr" &
PID=$!
TID=$(loop_thread_of "$PID" "$WORK/pendubotd.stderr")
[ -n "$TID" ] || { echo "rt-evidence.sh: no pendubot-rt thread" >&2; cat "$WORK/pendubotd.stderr" >&2; exit 1; }
sleep 1

echo "== 1. strace -c -p $TID (pendubot-rt alone) for ${SECS} s"
timeout -s INT "$SECS" strace -c -qq -o "$WORK/strace.txt" -p "$TID" || true
cat "$WORK/strace.txt"

echo "== 2. perf record -t $TID for ${SECS} s, with 3. cyclictest on cpu 0 meanwhile"
cyclictest -q -m -t1 -a0 -p80 -i500 -D"${SECS}" -h 2000 >"$WORK/cyclictest.txt" 2>&1 &
CT=$!
timeout -s INT "$SECS" perf record -q -F 2000 -g -t "$TID" -o "$WORK/perf.data" >/dev/null 2>&1 || true
wait "$CT" || true
perf report -i "$WORK/perf.data" --no-children --stdio --sort symbol 2>/dev/null \
  | grep -E '^ +[0-9]' | awk 'NR<=15'
echo "-- allocator, lock and syscall symbols among the loop's samples (none expected but the sleep):"
perf report -i "$WORK/perf.data" --no-children --stdio --sort symbol 2>/dev/null \
  | grep -E '^ +[0-9]' | grep -iE 'malloc|calloc|realloc|cfree|[^_]free\b|futex|mutex|mmap|munmap|brk|libc_write|__write' || echo "   none"
echo "-- cyclictest (cpu 0, SCHED_FIFO 80, 500 µs):"
grep -E '^# (Min|Avg|Max) Latencies' "$WORK/cyclictest.txt" || tail -3 "$WORK/cyclictest.txt"

set +e
wait "$PID"
RC=$?
PID=
set -e
echo "== pendubotd exit $RC"
grep -E 'loop stopped' "$WORK/pendubotd.stderr" | tail -1
if grep -qE '^ +[0-9.]+ +[0-9.]+ +[0-9]+ +[0-9]* *futex' "$WORK/strace.txt"; then
  echo "rt-evidence.sh: the loop thread made futex calls" >&2
  exit 1
fi
