#!/usr/bin/env bash
# Criterion benches of two builds, alternated group by group in one run, so
# that their ratios share the machine's state (a noisy 2-core VM swings by
# up to 2x between runs; repeat the whole script and take medians).
#
#   tools/bench-side-by-side.sh OLD_BENCH_BINARY NEW_BENCH_BINARY > log
#
# Each binary is a build's `target/release/deps/throughput-<hash>` (from
# `cargo bench --bench throughput --no-run` in that build's checkout); it
# runs from its own checkout, so it reads that checkout's assets.
set -euo pipefail
old=$1
new=$2
run() { # label binary group [extra criterion args]
  local label=$1 bin=$2 group=$3
  shift 3
  echo "=== $label $group"
  (cd "$(dirname "$bin")/../../.." &&
    "$bin" --bench "$group" --warm-up-time 1 --measurement-time 3 "$@" 2>&1 |
    grep -E "^throughput|time:|thrpt:")
}
for g in throughput/encode/mdlg-c1-fast throughput/bus throughput/interp \
  throughput/arm throughput/decompose throughput/eval; do
  run old "$old" "$g"
  run new "$new" "$g"
done
# The full searches take seconds per iteration: ten samples.
for g in throughput/encode/mdlg-c1-shared/ptp-5s throughput/encode/mdlg-c1/ptp-5s \
  throughput/encode/mdlg-c1/pvt5; do
  run old "$old" "$g" --sample-size 10
  run new "$new" "$g" --sample-size 10
done
