#!/usr/bin/env bash
# Run the suite (the Makefile's `make test`, inside tools/with_ros.sh): on PYTEST_JOBS pytest
# workers (default: one per core, at most 4) where pytest-xdist is installed, else in one
# process.  Every test has its own ROS domains (test/ros_harness.py gives each worker its
# own slice of them), so the workers do not see each other's processes.
set -euo pipefail
jobs="${PYTEST_JOBS:-$(python3 -c 'import os; print(min(len(os.sched_getaffinity(0)), 4))')}"
if [ "$jobs" != 1 ] && python3 -c 'import xdist' 2>/dev/null; then
  exec python3 -m pytest -p no:cacheprovider -n "$jobs" --dist worksteal "$@"
fi
exec python3 -m pytest -p no:cacheprovider "$@"
