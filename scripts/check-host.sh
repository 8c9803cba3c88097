#!/usr/bin/env bash
# Checks this host for running pendubotd in real time. Prints PASS/WARN/FAIL per item and exits
# 1 if any item FAILs (0 otherwise).
#   scripts/check-host.sh [--config /etc/pendubot/pendubot.toml] [--cpu N] [--priority P]
#                         [--stall-seconds S]
# The core and priority default to rt.cpu / rt.priority of the configuration (1 and 80).
# Limits are checked for the user pendubot (as systemd would apply them, see the unit) when the
# unit is installed, else for the calling shell. The last item measures the host's stalls with
# cyclictest for S seconds (default 10; 0 skips it) and recommends an rt.max_gap_ms.
set -uo pipefail

CONFIG=/etc/pendubot/pendubot.toml
CPU=""
PRIO=""
STALL_S=10
while [ $# -gt 0 ]; do
  case "$1" in
    --config) CONFIG="$2"; shift 2 ;;
    --cpu) CPU="$2"; shift 2 ;;
    --priority) PRIO="$2"; shift 2 ;;
    --stall-seconds) STALL_S="$2"; shift 2 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "check-host.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done

# rt.cpu / rt.priority from the [rt] table of the configuration, if readable.
toml_rt() {
  [ -r "$CONFIG" ] || return 0
  awk -v key="$1" '
    /^\[/ { in_rt = ($0 ~ /^\[rt\][[:space:]]*(#.*)?$/) ; next }
    in_rt && $1 == key && $2 == "=" { v = $3; sub(/#.*/, "", v); print v; exit }
  ' "$CONFIG"
}
[ -n "$CPU" ] || CPU="$(toml_rt cpu)"
[ -n "$PRIO" ] || PRIO="$(toml_rt priority)"
CPU="${CPU:-1}"
CPU="${CPU//\"/}"   # rt.cpu = "none" is written quoted
PRIO="${PRIO:-80}"
MAX_GAP_MS="$(toml_rt max_gap_ms)"
MAX_GAP_MS="${MAX_GAP_MS:-20}"
case "$STALL_S" in ''|*[!0-9]*) echo "check-host.sh: --stall-seconds needs a whole number, got $STALL_S" >&2; exit 2 ;; esac

FAILS=0
pass() { printf 'PASS  %-28s %s\n' "$1" "$2"; }
warn() { printf 'WARN  %-28s %s\n' "$1" "$2"; }
fail() { printf 'FAIL  %-28s %s\n' "$1" "$2"; FAILS=$((FAILS + 1)); }

# Whether CPU is in a kernel cpu list such as "1-3,5".
in_list() {
  local cpu="$1" list="$2" part lo hi
  IFS=',' read -ra parts <<<"$list"
  for part in "${parts[@]}"; do
    part="${part##*[!0-9-]}"      # drop flags such as "managed_irq,domain," prefixes
    [ -n "$part" ] || continue
    lo="${part%-*}"; hi="${part#*-}"
    if [ "$cpu" -ge "$lo" ] 2>/dev/null && [ "$cpu" -le "$hi" ] 2>/dev/null; then return 0; fi
  done
  return 1
}

echo "pendubotd host check: cpu $CPU, SCHED_FIFO priority $PRIO (config: $CONFIG)"
# rt.cpu = "none": the loop is not pinned, so there is no core to check (items 2-5, 7, 10, 11).
PINNED=1
if [ "$CPU" = none ]; then
  PINNED=0
  fail "rt.cpu" "\"none\": the loop is not pinned to an isolated core, as a rig needs; set rt.cpu (or pass --cpu N to check a core)"
fi
echo "kernel $(uname -r); $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')"

# 1. PREEMPT_RT
if [ "$(cat /sys/kernel/realtime 2>/dev/null)" = 1 ] || uname -v | grep -q 'PREEMPT_RT'; then
  pass "PREEMPT_RT kernel" "$(uname -v)"
else
  fail "PREEMPT_RT kernel" "not PREEMPT_RT: $(uname -v)"
fi

if [ "$PINNED" = 1 ]; then
# 2. The configured core exists and is online.
if [ -d "/sys/devices/system/cpu/cpu$CPU" ]; then
  online="$(cat "/sys/devices/system/cpu/cpu$CPU/online" 2>/dev/null || echo 1)"
  if [ "$online" = 1 ]; then pass "cpu $CPU present" "online"; else fail "cpu $CPU present" "offline"; fi
else
  fail "cpu $CPU present" "no such cpu (rt.cpu)"
fi

# 3-5. Isolation of the core on the kernel command line.
CMDLINE="$(cat /proc/cmdline)"
for param in isolcpus nohz_full rcu_nocbs; do
  val="$(tr ' ' '\n' <<<"$CMDLINE" | sed -n "s/^$param=//p" | tail -n1)"
  if [ -z "$val" ]; then
    if [ "$param" = isolcpus ]; then
      fail "$param" "not set: add $param=$CPU to the kernel command line"
    else
      warn "$param" "not set: add $param=$CPU to the kernel command line"
    fi
  elif in_list "$CPU" "$val"; then
    pass "$param" "$val contains cpu $CPU"
  else
    fail "$param" "$val does not contain cpu $CPU"
  fi
done

fi

# 6. RT throttling: -1 (off) is best for a pinned loop; the default 950000 leaves 5 % to others.
rt_runtime="$(cat /proc/sys/kernel/sched_rt_runtime_us 2>/dev/null || echo unknown)"
case "$rt_runtime" in
  -1) pass "RT throttling" "sched_rt_runtime_us = -1 (off)" ;;
  unknown) warn "RT throttling" "cannot read /proc/sys/kernel/sched_rt_runtime_us" ;;
  *) warn "RT throttling" "sched_rt_runtime_us = $rt_runtime: a runaway loop is throttled, not fatal; -1 disables" ;;
esac

if [ "$PINNED" = 1 ]; then
# 7. CPU frequency governor of the core.
gov_file="/sys/devices/system/cpu/cpu$CPU/cpufreq/scaling_governor"
if [ -r "$gov_file" ]; then
  gov="$(cat "$gov_file")"
  if [ "$gov" = performance ]; then pass "cpu $CPU governor" "performance"
  else fail "cpu $CPU governor" "$gov: set 'performance' (cpupower frequency-set -g performance)"; fi
else
  warn "cpu $CPU governor" "no cpufreq (virtual machine or fixed clock)"
fi

fi

# 8-9. Limits: RLIMIT_RTPRIO and RLIMIT_MEMLOCK.
UNIT=/etc/systemd/system/pendubotd.service
if [ -r "$UNIT" ]; then
  unit_rtprio="$(sed -n 's/^LimitRTPRIO=//p' "$UNIT" | tail -n1)"
  unit_memlock="$(sed -n 's/^LimitMEMLOCK=//p' "$UNIT" | tail -n1)"
  if [ -n "$unit_rtprio" ] && { [ "$unit_rtprio" = infinity ] || [ "$unit_rtprio" -ge "$PRIO" ]; }; then
    pass "rtprio limit (unit)" "LimitRTPRIO=$unit_rtprio >= $PRIO"
  else
    fail "rtprio limit (unit)" "LimitRTPRIO=${unit_rtprio:-unset} in $UNIT, need >= $PRIO"
  fi
  if [ "$unit_memlock" = infinity ]; then pass "memlock limit (unit)" "LimitMEMLOCK=infinity"
  else fail "memlock limit (unit)" "LimitMEMLOCK=${unit_memlock:-unset}, need infinity"; fi
  grep -q '^AmbientCapabilities=.*CAP_SYS_NICE' "$UNIT" && grep -q '^AmbientCapabilities=.*CAP_IPC_LOCK' "$UNIT" \
    && pass "capabilities (unit)" "CAP_SYS_NICE CAP_IPC_LOCK" \
    || fail "capabilities (unit)" "AmbientCapabilities needs CAP_SYS_NICE CAP_IPC_LOCK"
  if grep -q '^RestrictRealtime=yes' "$UNIT"; then fail "RestrictRealtime (unit)" "must not be set"; fi
  aff="$(sed -n 's/^CPUAffinity=//p' "$UNIT" | tail -n1 | tr ' ' ',')"
  if [ -z "$aff" ] || in_list "$CPU" "$aff"; then pass "CPUAffinity (unit)" "${aff:-unset} allows cpu $CPU"
  else fail "CPUAffinity (unit)" "$aff excludes rt.cpu = $CPU"; fi
else
  rtprio="$(ulimit -r)"; memlock="$(ulimit -l)"
  if [ "$(id -u)" = 0 ] || [ "$rtprio" = unlimited ] || [ "$rtprio" -ge "$PRIO" ]; then
    pass "rtprio limit (shell)" "ulimit -r = $rtprio$( [ "$(id -u)" = 0 ] && echo ', root')"
  else
    fail "rtprio limit (shell)" "ulimit -r = $rtprio < $PRIO (unit not installed)"
  fi
  if [ "$memlock" = unlimited ] || [ "$(id -u)" = 0 ]; then
    pass "memlock limit (shell)" "ulimit -l = $memlock$( [ "$(id -u)" = 0 ] && echo ', root')"
  else
    warn "memlock limit (shell)" "ulimit -l = $memlock KiB (unit not installed; the unit sets infinity)"
  fi
fi

if [ "$PINNED" = 1 ]; then
# 10. Nothing else pinned at a higher SCHED_FIFO priority on the core (best effort).
if command -v ps >/dev/null; then
  others="$(ps -eLo pid=,rtprio=,psr=,comm= 2>/dev/null | awk -v c="$CPU" -v p="$PRIO" '$2 != "-" && $2 >= p && $3 == c && $4 !~ /^(migration|watchdog|ksoftirqd|irq\/|rcu|cpuhp|pendubot)/' | head -n 5)"
  if [ -z "$others" ]; then pass "competing RT threads" "none at priority >= $PRIO on cpu $CPU"
  else warn "competing RT threads" "$(echo "$others" | tr '\n' ';')"; fi
fi

# 11. Device interrupts on the core: each one delays the loop's wake-up by its handler. A
# managed IRQ (virtio-blk, NVMe queues) cannot be moved; choose another rt.cpu then.
irqs_here=""
for d in /proc/irq/[0-9]*; do
  [ -r "$d/effective_affinity_list" ] || continue
  eff="$(cat "$d/effective_affinity_list" 2>/dev/null)"
  [ -n "$eff" ] && in_list "$CPU" "$eff" || continue
  n="${d##*/}"
  name="$(awk -v n="$n:" '$1 == n { print $NF }' /proc/interrupts)"
  count="$(awk -v n="$n:" -v col=$((CPU + 2)) '$1 == n { print $col }' /proc/interrupts)"
  [ "${count:-0}" -gt 100 ] 2>/dev/null && irqs_here="$irqs_here $n:$name($count)"
done
if [ -z "$irqs_here" ]; then pass "device IRQs on cpu $CPU" "none active"
else warn "device IRQs on cpu $CPU" "active:$irqs_here; move them (/proc/irq/N/smp_affinity_list, irqaffinity=) or choose another rt.cpu"; fi

fi

# 12. The PM QoS device the daemon holds (rt.cpu_dma_latency_us): root's, unless the udev rule
# of scripts/install.sh gives it to the group pendubot.
dma=/dev/cpu_dma_latency
if [ ! -e "$dma" ]; then warn "cpu_dma_latency" "$dma missing: idle CPUs may wake late"
elif [ "$(stat -c %G "$dma")" = pendubot ] && [ "$(( 0$(stat -c %a "$dma") & 020 ))" != 0 ]; then
  pass "cpu_dma_latency" "$dma writable by group pendubot"
else
  warn "cpu_dma_latency" "$dma is $(stat -c '%U:%G %a' "$dma"): the unit's user cannot hold it; install the udev rule (scripts/install.sh)"
fi

# 13. The host's stalls: the longest wake-up latency cyclictest sees in STALL_S seconds on the
# loop's core at its priority. rt.max_gap_ms (the longest gap between two periods before the
# loop stops on a stall fault) must stay well above it; the 20 ms default is for a real
# real-time host. A short run is a sample: rarer, longer stalls need a longer one.
if [ "$STALL_S" -gt 0 ]; then
  if ! command -v cyclictest >/dev/null; then
    warn "host stalls" "cyclictest not installed: apt-get install rt-tests (then rerun; rt.max_gap_ms = $MAX_GAP_MS is unchecked)"
  else
    ct_args=(-q -m -D "$STALL_S" -i 500 -t 1)
    [ "$PINNED" = 1 ] && ct_args+=(-a "$CPU")
    [ "$(id -u)" = 0 ] && ct_args+=(-p "$PRIO")
    echo "measuring the host's stalls: cyclictest ${ct_args[*]} ($STALL_S s)"
    max_us="$(cyclictest "${ct_args[@]}" 2>/dev/null | sed -n 's/.*Max: *\([0-9]*\).*/\1/p' | sort -n | tail -n1)"
    if [ -z "$max_us" ]; then
      warn "host stalls" "cyclictest gave no result (run as root for SCHED_FIFO)"
    else
      max_ms=$(( (max_us + 999) / 1000 ))
      # Twice the longest stall seen, in whole 5 ms, and never below the 20 ms default.
      rec=$(( (2 * max_ms + 4) / 5 * 5 ))
      [ "$rec" -lt 20 ] && rec=20
      what="longest wake-up latency ${max_us} us in ${STALL_S} s"
      if [ "$(( 2 * max_ms ))" -le "$MAX_GAP_MS" ]; then
        pass "host stalls" "$what; rt.max_gap_ms = $MAX_GAP_MS has room (recommended: $rec)"
      else
        warn "host stalls" "$what; rt.max_gap_ms = $MAX_GAP_MS is too tight here: set rt.max_gap_ms = $rec (a host that stalls this long is no real-time host: sim and development only)"
      fi
    fi
  fi
fi

echo
if [ "$FAILS" -gt 0 ]; then
  echo "$FAILS item(s) FAIL: this host is not ready for the rig (sim runs still work)."
  exit 1
fi
echo "no FAIL: ready (check the WARN items)."
