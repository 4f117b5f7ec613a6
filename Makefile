# Entry points of arm_kinematics. `make test` on a fresh clone sets everything up
# (tools/bootstrap.sh: .venv from PyPI, colcon build) and runs the tests. Every recipe
# sources tools/env.sh first: DDS discovery on localhost only, ROS_DOMAIN_ID, the venv, install/.
SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
ENV := export ARM_KINEMATICS_REPO='$(CURDIR)' && . '$(CURDIR)/tools/env.sh'
PYTEST_ARGS ?=

.PHONY: setup test test-fast demo bench soak lint clean distclean

setup:
	@$(ENV) && tools/bootstrap.sh

# pytest's exit code 5 (no test collected) is a failure like any other non-zero code.
test: setup
	@$(ENV) && rc=0 && python -m pytest test $(PYTEST_ARGS) || rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo 'make test: pytest ran no tests' >&2; fi; exit $$rc

# The pure core only (no DDS, nothing slow): about half a minute.
test-fast: setup
	@$(ENV) && python -m pytest test -m 'not ros and not slow' $(PYTEST_ARGS)

demo: setup
	@$(ENV) && python -m arm_kinematics.demo

bench: setup
	@$(ENV) && tools/bootstrap.sh bench && python bench/run.py

# The load of test/test_load.py, longer (fk_node 60 s at 1 kHz, ik_node 100 000 requests):
# figures printed, exit 1 when a check fails. SOAK_ARGS, e.g. --fk-seconds 600.
SOAK_ARGS ?=
soak: setup
	@$(ENV) && python test/soak_load.py $(SOAK_ARGS)

lint: setup
	@$(ENV) && python -m pytest test -m linter $(PYTEST_ARGS)

# Build outputs and stamps; the venv and pip's cache stay (distclean removes them too).
clean:
	@$(ENV) && rm -rf build install log .stamps .pytest_cache .hypothesis

distclean: clean
	rm -rf .venv .cache
