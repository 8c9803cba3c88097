#!/usr/bin/env bash
# Benchmark, not a test: the daemon's loop against cyclictest, one after the other, at the same
# period, SCHED_FIFO priority and core; then the logger's sustained throughput into MCAP.
#   scripts/latency-compare.sh [--seconds S] [--cpu N] [--priority P] [--no-logger] [--daemon-arg ARG]...
# (--daemon-arg passes ARG on to pendubotd, e.g. --daemon-arg --disturb --daemon-arg 2:1:3:0.2 for
# knocks that keep the planner thread busy, or --daemon-arg --set --daemon-arg planner.enabled=false.)
# Needs root (SCHED_FIFO, mlockall) for meaningful figures; installs rt-tests with apt-get if
# cyclictest is missing. Prints wake-up latency (min, p50, p99, p99.9, max, in µs) of both and
# the ratio daemon/cyclictest, then samples/s and bytes per sample of the MCAP writer.
set -euo pipefail

SECONDS_EACH=10
CPU=1
PRIO=80
LOGGER=1
DAEMON_ARGS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) SECONDS_EACH="$2"; shift 2 ;;
    --cpu) CPU="$2"; shift 2 ;;
    --priority) PRIO="$2"; shift 2 ;;
    --no-logger) LOGGER=0; shift ;;
    --daemon-arg) DAEMON_ARGS+=("$2"); shift 2 ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "latency-compare.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
PERIOD_US=500
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

if ! command -v cyclictest >/dev/null; then
  echo "== installing rt-tests (cyclictest)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq rt-tests >/dev/null
fi

echo "== machine"
echo "cpu:    $(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -n1), $(nproc) cpus"
echo "kernel: $(uname -r) ($(uname -v))"
if [ "$(cat /sys/kernel/realtime 2>/dev/null)" = 1 ] || uname -v | grep -q PREEMPT_RT; then
  echo "PREEMPT_RT: yes"
else
  echo "PREEMPT_RT: no"
fi
echo "period ${PERIOD_US} µs, SCHED_FIFO ${PRIO}, cpu ${CPU}, ${SECONDS_EACH} s each"

echo "== building pendubotd (release)"
(cd "$ROOT" && cargo build --release -q -p pendubotd)

# A configuration copy with its own log directory; throw schedules from config/schedules or,
# if not recorded yet, short constant ones (the loop's timing does not depend on them).
cp "$ROOT"/config/*.toml "$WORK/"
mkdir -p "$WORK/schedules" "$WORK/logs"
for s in r_to_u ur_to_r ru_to_r; do
  if [ -f "$ROOT/config/schedules/$s.toml" ]; then
    cp "$ROOT/config/schedules/$s.toml" "$WORK/schedules/"
  else
    python3 -c "print('period_s = 0.0005'); print('u = [' + ', '.join(['0.5'] * 400) + ']')" \
      >"$WORK/schedules/$s.toml"
  fi
done

# A benchmark measures the wake-ups it gets, stalls included: the stall and overrun faults
# (which would end the run on a VM whose vCPU the host takes away for tens of ms) are lifted.
# Device interrupts on the loop's core delay its wake-ups (the log writer's disk completions,
# for one); they are counted over the daemon's run and listed below.
irq_snapshot() {
  awk -v col=$((CPU + 2)) '$1 ~ /^[0-9]+:$/ { print $1 " " $NF "\t" $col }' /proc/interrupts 2>/dev/null
}
irq_snapshot >"$WORK/irq.before"

echo "== pendubotd --bench-latency $SECONDS_EACH (sim board, hybrid controller, MCAP logging)"
"$ROOT/target/release/pendubotd" --config "$WORK/pendubot.toml" --log-dir "$WORK/logs" \
  --set daemon.start=armed --set "daemon.socket=$WORK/control.sock" \
  --set rt.require_realtime=false --set "rt.cpu=$CPU" --set "rt.priority=$PRIO" \
  --set "rt.period_us=$PERIOD_US" --set rt.max_gap_ms=10000 \
  --set rt.max_consecutive_overruns=100000 --bench-latency "$SECONDS_EACH" \
  ${DAEMON_ARGS[@]+"${DAEMON_ARGS[@]}"} \
  >"$WORK/daemon.json" 2>"$WORK/daemon.err" || { cat "$WORK/daemon.err" >&2; exit 1; }

irq_snapshot >"$WORK/irq.after"
echo "device interrupts on cpu $CPU during the daemon's run:"
join -t "$(printf '\t')" <(sort "$WORK/irq.before") <(sort "$WORK/irq.after") \
  | awk -F'\t' '$3 - $2 > 0 { printf "  %-28s %d\n", $1, $3 - $2; any = 1 }
                END { if (!any) print "  none" }'

echo "== cyclictest -p $PRIO -a $CPU -i $PERIOD_US -D $SECONDS_EACH -m -q -h 2000"
cyclictest -p "$PRIO" -a "$CPU" -t 1 -i "$PERIOD_US" -D "$SECONDS_EACH" -m -q -h 2000 \
  >"$WORK/cyclictest.txt"

python3 - "$WORK/daemon.json" "$WORK/cyclictest.txt" <<'PY'
import json, sys

d = json.load(open(sys.argv[1]))
lat = d["latency_ns"]
daemon = {k: lat[k] / 1000.0 for k in ("min", "p50", "p99", "p999", "max")}

# cyclictest -h: "NNNNNN CCCCCC" per 1 µs bucket, "# Min/Max Latencies", "# Histogram Overflows".
counts, mn, mx, overflow = {}, None, None, 0
for line in open(sys.argv[2]):
    parts = line.split()
    if not parts:
        continue
    if parts[0].isdigit() and len(parts) >= 2:
        counts[int(parts[0])] = int(parts[1])
    elif line.startswith("# Min Latencies"):
        mn = int(parts[-1])
    elif line.startswith("# Max Latencies"):
        mx = int(parts[-1])
    elif line.startswith("# Histogram Overflows"):
        overflow = int(parts[-1])
total = sum(counts.values()) + overflow

def quantile(q):
    need, seen = q * total, 0
    for us in sorted(counts):
        seen += counts[us]
        if seen >= need:
            return float(us)
    return float(mx)

cyc = {"min": float(mn), "p50": quantile(0.5), "p99": quantile(0.99),
       "p999": quantile(0.999), "max": float(mx)}
print()
print("wake-up latency, µs   %8s %8s %8s %8s %8s   samples" % ("min", "p50", "p99", "p99.9", "max"))
row = lambda name, s, n: print("%-20s  %8.1f %8.1f %8.1f %8.1f %8.1f   %d" % (
    (name, s["min"], s["p50"], s["p99"], s["p999"], s["max"], n)))
row("pendubotd loop", daemon, d["cycles"])
row("cyclictest", cyc, total)
ratio = {k: (daemon[k] / cyc[k] if cyc[k] > 0 else float("nan")) for k in daemon}
print("%-20s  %8.2f %8.2f %8.2f %8.2f %8.2f" % (("ratio daemon/cyc",) + tuple(ratio[k] for k in ("min", "p50", "p99", "p999", "max"))))
c = d["compute_ns"]
print()
print("pendubotd compute per period, µs: p50 %.1f  p99 %.1f  max %.1f; overruns %d, skipped %d"
      % (c["p50"] / 1000, c["p99"] / 1000, c["max"] / 1000, d["overruns"], d["skipped"]))
lg = d["log"]
print("pendubotd log at 2 kHz: %d states, %d bytes = %.1f bytes per state (all topics), %d drops"
      % (lg["states"], lg["bytes"], lg["bytes_per_state"], lg["drops"]))
PY

if [ "$LOGGER" = 1 ]; then
  echo
  echo "== logger throughput (cargo bench -p pendubot-log --bench writer, 20 000 samples per run)"
  (cd "$ROOT" && cargo bench -q -p pendubot-log --bench writer -- --warm-up-time 1 --measurement-time 3 2>&1) \
    | grep -E 'bytes/sample|thrpt' | sed 's/^ */  /'
fi
