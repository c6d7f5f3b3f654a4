# twbmr_ros: every target sets up ROS 2 Jazzy (sourced, or a local venv of PyPI wheels),
# builds the package with colcon and runs from the install tree.
SHELL := /bin/bash
WITH_ROS := tools/with_ros.sh
PYTEST_ARGS ?=
BENCH_ARGS ?=
DEMO_OUTPUT ?= demo_output
CONFIG ?=

.PHONY: all build test test-unit demo bench docs docs-figures docs-benchmark lint clean

all: test

build:
	$(WITH_ROS) true

# Every test that asserts closed-loop behaviour runs in lockstep or on simulation time, so
# the suite needs no reruns: a failure is a failure.
test:
	$(WITH_ROS) tools/run_tests.sh test $(PYTEST_ARGS)

# The tests that start no ROS process and use no DDS (test/conftest.py marks the others
# `ros`: every test of test/nodes/ and each that uses DDS elsewhere), in about 2 minutes.
test-unit:
	$(WITH_ROS) tools/run_tests.sh test -m "not ros" $(PYTEST_ARGS)

demo:
	$(WITH_ROS) python3 -m twbmr_ros.apps.demo --output $(DEMO_OUTPUT) $(if $(CONFIG),--config $(CONFIG))

# Every performance figure beside its reference, in under 3 minutes (BENCH_ARGS: --quick,
# --json FILE, --domain-id N).
bench:
	$(WITH_ROS) python3 -m twbmr_ros.apps.benchmark $(BENCH_ARGS)

# The docs site (doc/) into build/docs/html, warnings as errors (a broken reference fails).
docs:
	$(WITH_ROS) tools/build_docs.sh

# The pictures of the docs, from the commands that make them (commit doc/figures/).
docs-figures:
	$(WITH_ROS) tools/docs_figures.sh

# The figures of the Performance page (commit doc/benchmark.json).
docs-benchmark:
	$(WITH_ROS) python3 -m twbmr_ros.apps.benchmark --json doc/benchmark.json

lint:
	$(WITH_ROS) python3 -m pytest -p no:cacheprovider test -m linter

clean:
	rm -rf build install log
