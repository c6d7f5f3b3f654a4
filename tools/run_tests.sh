#!/usr/bin/env bash
# Run the suite (the Makefile's `make test`, inside tools/with_ros.sh) on pytest-xdist workers
# where it is installed: by default one per core, at most 2 (PYTEST_JOBS=N sets it;
# PYTEST_JOBS=1 runs it in one process, as where xdist is missing).  The tests that use DDS
# form one xdist group (test/conftest.py): they run one at a time on one worker, as in one
# process, while the in-process tests (the physics, the goldens, the linters) run beside them
# on the other; every test has its own ROS domains (test/ros_harness.py gives each worker its
# own slice of them), so the workers never see each other's processes.
# The 30 slowest tests are listed at the end and written to test-durations.txt (the CI keeps
# it as an artefact).
set -euo pipefail
jobs="${PYTEST_JOBS:-auto}"
durations=test-durations.txt
if [ "$jobs" = auto ]; then
  jobs="$(python3 -c 'import os; print(min(len(os.sched_getaffinity(0)), 2))')"
fi
args=(-p no:cacheprovider -p no:rerunfailures --durations=30)
if [ "$jobs" != 1 ] && python3 -c 'import xdist' 2>/dev/null; then
  args+=(-n "$jobs" --dist loadgroup)
fi
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
python3 -m pytest "${args[@]}" "$@" | tee "$log" || status=$?
sed -n '/slowest 30 durations/,/^$/p' "$log" > "$durations"
exit "$status"
