# Sourced by the benchmark scripts (syscalls.sh, rt-evidence.sh), not run: finds the daemon's
# loop thread once it runs.
#   loop_thread_of PID STDERR_FILE  → prints the TID of `pendubot-rt` in PID, once the daemon
#   has logged "control loop running" to STDERR_FILE (10 s at most); prints nothing if not.
loop_thread_of() {
  local pid="$1" err="$2" tid="" t
  for _ in $(seq 1 100); do
    for t in /proc/"$pid"/task/*; do
      if [ "$(cat "$t/comm" 2>/dev/null)" = pendubot-rt ]; then tid=${t##*/}; fi
    done
    [ -n "$tid" ] && grep -q 'control loop running' "$err" 2>/dev/null && break
    sleep 0.1
  done
  echo "$tid"
}
