# Entry points of arm_kinematics. `make test` on a fresh clone sets everything up
# (tools/bootstrap.sh: .venv from PyPI, colcon build) and runs the tests. Every recipe
# sources tools/env.sh first: DDS discovery on localhost only, ROS_DOMAIN_ID, the venv, install/.
SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
ENV := export ARM_KINEMATICS_REPO='$(CURDIR)' && . '$(CURDIR)/tools/env.sh'
PYTEST_ARGS ?=

.PHONY: setup test test-load test-fast demo bench soak lint clean distclean

setup:
	@$(ENV) && tools/bootstrap.sh

# Two pytest runs, one command: the tests in parallel on TEST_WORKERS pytest-xdist workers (each
# on a ROS domain of its own: test/conftest.py), then the `serial` ones alone (load, stop,
# confinement, browser: they time things or watch the network). Fails when either fails.
# pytest's exit code 5 (no test collected) is a failure like any other non-zero code: in either
# run when PYTEST_ARGS is empty, else (e.g. -k picking tests of one run) when both collect none.
TEST_WORKERS ?= 2
test: setup
	@$(ENV) && parallel=0 && serial=0 && \
	  { python -m pytest test --part parallel -n $(TEST_WORKERS) $(PYTEST_ARGS) || parallel=$$?; } && \
	  { python -m pytest test --part serial $(PYTEST_ARGS) || serial=$$?; } && \
	  rc=0 && for code in $$parallel $$serial; do \
	    if [ $$code -ne 0 ] && [ $$code -ne 5 ]; then rc=$$code; break; fi; done && \
	  if [ $$rc -eq 0 ] && { [ $$parallel -eq 5 ] && [ $$serial -eq 5 ] || \
	      { [ -z '$(strip $(PYTEST_ARGS))' ] && [ $$((parallel + serial)) -ne 0 ]; }; }; then \
	    echo 'make test: pytest ran no tests (in the parallel or the serial run)' >&2; rc=5; fi && \
	  exit $$rc

# make test with two busy loops beside it (each a shell spinning on one core, killed at the
# end): the suite must hold under load (both cores of a 2-core machine taken).
test-load: setup
	@$(ENV) && busy() { while :; do :; done; }; busy & one=$$!; busy & two=$$!; \
	  trap 'kill $$one $$two 2> /dev/null || true' EXIT; \
	  echo "make test-load: busy loops $$one and $$two running beside the suite" >&2; \
	  $(MAKE) --no-print-directory test

# The pure core only (no DDS, nothing slow): about half a minute.
test-fast: setup
	@$(ENV) && python -m pytest test -m 'not ros and not slow' $(PYTEST_ARGS)

demo: setup
	@$(ENV) && python -m arm_kinematics.demo

bench: setup
	@$(ENV) && tools/bootstrap.sh bench && python bench/run.py

# The load of test/test_load.py, longer (fk_node 60 s at 1 kHz, ik_node 100 000 requests):
# figures printed, exit 1 when a check fails. SOAK_ARGS, e.g. --fk-seconds 600. Then the
# many tries that make test keeps few of: the rigid-body 95 % intervals over 200 repetitions.
SOAK_ARGS ?=
soak: setup
	@$(ENV) && python test/soak_load.py $(SOAK_ARGS) && \
	  ARM_KINEMATICS_COVERAGE_REPETITIONS=200 python -m pytest -q -p no:cacheprovider \
	    test/test_rigid_body_identification.py -k 95_percent

lint: setup
	@$(ENV) && python -m pytest test -m linter $(PYTEST_ARGS)

# Build outputs and stamps; the venv and pip's cache stay (distclean removes them too).
clean:
	@$(ENV) && rm -rf build install log .stamps .pytest_cache .hypothesis

distclean: clean
	rm -rf .venv .cache
