#!/bin/bash
# Copyright 2026 The twbmr_ros Authors
# Licensed under the Apache License, Version 2.0 (see LICENSE).
#
# Run the in-process benchmarks (benchmarks/bench_integrator, bench_control, bench_sweep) of
# several checkouts side by side, alternately, in one run on one machine: the redesign's "no
# figure worse by more than 5 %" check.  Each benchmark imports the package of its own
# checkout (bench_integrator.py was bench_core.py before the cleanup).
#
#   git worktree add /tmp/before 82264a8      # the last commit before the redesign
#   tools/with_ros.sh tools/compare_benchmarks.sh 3 /tmp/before .
set -euo pipefail
rounds=${1:?usage: compare_benchmarks.sh ROUNDS CHECKOUT...}
shift
for round in $(seq "$rounds"); do
  for root in "$@"; do
    for bench in bench_integrator bench_control bench_sweep; do
      extra=()
      [ "$bench" = bench_sweep ] && extra=(--robots 2000)
      script="$root/benchmarks/$bench.py"
      [ "$bench" = bench_integrator ] && [ ! -f "$script" ] && script="$root/benchmarks/bench_core.py"
      echo "== round $round $root $bench"
      python3 "$script" "${extra[@]}"
    done
  done
done
