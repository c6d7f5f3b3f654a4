#!/usr/bin/env bash
# Run the suite (the Makefile's `make test`, inside tools/with_ros.sh): in one process, or on
# PYTEST_JOBS pytest workers where pytest-xdist is installed (PYTEST_JOBS=auto: one per core,
# at most 4).  Every test has its own ROS domains (test/ros_harness.py gives each worker its
# own slice of them), so the workers do not see each other's processes, and the tests that use
# DDS run one at a time on one worker (one xdist group, test/conftest.py) beside the in-process
# ones.  One process is the default: on 2 cores the second worker is a busy core beside every
# DDS test, and the tests that start a load of their own would then run beside two.
# The ten slowest tests are listed at the end.
set -euo pipefail
jobs="${PYTEST_JOBS:-1}"
if [ "$jobs" = auto ]; then
  jobs="$(python3 -c 'import os; print(min(len(os.sched_getaffinity(0)), 4))')"
fi
if [ "$jobs" != 1 ] && python3 -c 'import xdist' 2>/dev/null; then
  exec python3 -m pytest -p no:cacheprovider -p no:rerunfailures --durations=10 -n "$jobs" --dist loadgroup "$@"
fi
exec python3 -m pytest -p no:cacheprovider -p no:rerunfailures --durations=10 "$@"
