#!/usr/bin/env bash
# Run the suite (the Makefile's `make test`, inside tools/with_ros.sh) on pytest-xdist workers
# where it is installed: by default one per core, at most 2 (PYTEST_JOBS=N sets it;
# PYTEST_JOBS=1 runs it in one process, as where xdist is missing).  The tests that use DDS
# form one xdist group (test/conftest.py): they run one at a time on one worker, as in one
# process, while the in-process tests (the physics, the goldens, the linters) run beside them
# on the other; every test has its own ROS domains (test/ros_harness.py gives each worker its
# own slice of them), so the workers never see each other's processes.
# The ten slowest tests are listed at the end.
set -euo pipefail
jobs="${PYTEST_JOBS:-auto}"
if [ "$jobs" = auto ]; then
  jobs="$(python3 -c 'import os; print(min(len(os.sched_getaffinity(0)), 2))')"
fi
if [ "$jobs" != 1 ] && python3 -c 'import xdist' 2>/dev/null; then
  exec python3 -m pytest -p no:cacheprovider -p no:rerunfailures --durations=10 -n "$jobs" --dist loadgroup "$@"
fi
exec python3 -m pytest -p no:cacheprovider -p no:rerunfailures --durations=10 "$@"
