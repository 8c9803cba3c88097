#!/usr/bin/env bash
# Times `.ci/run` on a fresh clone of a commit, step by step: the figures of docs/performance.md's
# "The suite's time" section.
#
#   scripts/suite-time.sh [COMMIT] [DIR]
#
# Clones COMMIT (default HEAD) of this repository into DIR (default target/suite-time/<commit>,
# removed first), then runs .ci/run's three steps there, timing each, with the release build of
# the tests split from their run (`cargo test --no-run`, then the same command again, which then
# only runs; --timings leaves target/cargo-timings/ in the clone). Prints `uptime` before and
# after: the machine is shared, so say what the load was.
# Each step prints its wall time and its CPU time (user + sys). The cargo cache
# (~/.cargo/registry) is warm; nothing else is.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
COMMIT="${1:-HEAD}"
SHA="$(git -C "$ROOT" rev-parse --short "$COMMIT")"
DIR="${2:-$ROOT/target/suite-time/$SHA}"
rm -rf "$DIR"
git clone -q --no-local "$ROOT" "$DIR"
git -C "$DIR" checkout -q "$SHA"
cd "$DIR"
unset CARGO_TARGET_DIR
step() {
  local name="$1"; shift
  # wall, user and system seconds of the step and its children (user + sys is what the load of
  # other users changes least).
  /usr/bin/time -f "%e %U %S" -o "$DIR/step.time" "$@"
  read -r wall user sys <"$DIR/step.time"
  printf '== %-24s wall %7.1f s   cpu (user+sys) %7.1f s\n' "$name" "$wall" \
    "$(echo "$user + $sys" | bc)" | tee -a "$DIR/times.txt"
}
echo "commit $SHA, $(nproc) CPUs, start: $(uptime)" | tee "$DIR/times.txt"
T0=$(date +%s)
step "fmt --check" cargo fmt --all --check
step "clippy" cargo clippy -q --workspace --all-targets -- -D warnings
step "test build (--no-run)" cargo test -q --workspace --release --no-run --timings
step "test run" cargo test -q --workspace --release
echo "== total wall $(($(date +%s) - T0)) s" | tee -a "$DIR/times.txt"
echo "end: $(uptime)" | tee -a "$DIR/times.txt"
