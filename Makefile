# ARDS: `make demo` runs a full simulated drilling trial with a report; `make test` runs every test.
# Both do their own set-up (scripts/setup.sh) and are fast the second time.

VENV      := .venv
PY        := $(VENV)/bin/python
BUILD_DIR := build/py
# Rebuild the compiled parts when any of their sources change; Python is installed editable.
CPP_SOURCES := $(shell find CMakeLists.txt pyproject.toml lcm_types firmware_proto host_cpp tests/cpp -not -path 'firmware_proto/board/*' \
                 -type f \( -name '*.txt' -o -name '*.toml' -o -name '*.lcm' -o -name '*.csv' \
                 -o -name '*.in' -o -name '*.c' -o -name '*.h' -o -name '*.cpp' -o -name '*.hpp' -o -name '*.json' \) 2>/dev/null)
PIP_EXTRAS ?= host,dev
PYTEST_ARGS ?=
DEMO_ARGS ?= --scenario near-complete-attached --seed 1 --out out/demo
comma := ,
# $(call pip_install,EXTRAS): the editable install of ards with those extras (C++ in BUILD_DIR).
pip_install = $(PY) -m pip install -q --no-build-isolation -e ".[$(1)]" \
  -Cbuild-dir=$(BUILD_DIR) -Ceditable.mode=redirect -Ccmake.define.ARDS_BUILD_TESTS=ON

.PHONY: setup build demo test test-cpp test-py test-rig test-browser test-ros test-campaign firmware test-firmware lint format clean

setup: $(VENV)/.ards-setup
$(VENV)/.ards-setup: scripts/setup.sh pyproject.toml
	bash scripts/setup.sh
	touch $@

build: $(VENV)/.ards-built
$(VENV)/.ards-built: $(VENV)/.ards-setup $(CPP_SOURCES)
	bash scripts/setup.sh >/dev/null  # cheap: re-checks the multicast route and packages
	$(call pip_install,$(PIP_EXTRAS))
	touch $@

demo: build
	bash scripts/demo.sh $(DEMO_ARGS)

lint: build
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	git ls-files -- '*.c' '*.h' '*.cpp' '*.hpp' | xargs -r $(VENV)/bin/clang-format --dry-run -Werror
	$(VENV)/bin/mypy  # [tool.mypy]: all of ards, strict on workflow, sampler, proto, planner
	MYPYPATH=host_py $(VENV)/bin/python -m mypy.stubtest ards._host \
	  --allowlist host_cpp/python/stubtest_allowlist.txt  # _host.pyi against the compiled module
	$(VENV)/bin/lint-imports  # [tool.importlinter]: the layers, the simulator kept out

format: build
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .
	git ls-files -- '*.c' '*.h' '*.cpp' '*.hpp' | xargs -r $(VENV)/bin/clang-format -i

test: lint test-cpp test-py

test-cpp: build
	ctest --test-dir $(BUILD_DIR) --output-on-failure

test-py: build
	bash scripts/setup.sh >/dev/null
	$(VENV)/bin/pytest $(PYTEST_ARGS)

# The whole simulated rig in real time (`ards up --sim`): trials, lost streams, replay. Minutes of
# wall time; on a host that wakes processes late the tests widen the watchdogs (see the module).
test-rig: build
	bash scripts/setup.sh >/dev/null
	ARDS_RIG_HIL=1 $(VENV)/bin/pytest tests/hil/test_rig_hil.py -v -s $(PYTEST_ARGS)

# The operator page in Debian's headless chromium during `ards up --sim` (about 2 minutes);
# it writes docs/operator_view.png. Installs chromium and the browser extra (playwright) first.
test-browser: $(VENV)/.ards-browser
	ARDS_BROWSER=1 ARDS_SCREENSHOT=docs/operator_view.png \
	  $(VENV)/bin/pytest tests/hil/test_operator_browser.py -v -s $(PYTEST_ARGS)
$(VENV)/.ards-browser: $(VENV)/.ards-built
	ARDS_SETUP_EXTRAS=browser bash scripts/setup.sh >/dev/null
	$(call pip_install,$(PIP_EXTRAS)$(comma)browser)
	touch $@

# The arm bridge's long tests: a lockstep trial through it, and over ROS 1 (roscore, the
# joint-space simulated robot, `ards arm-bridge`, a whole `ards up --sim --arm ros` trial).
# Minutes; installs the ROS 1 packages first.
test-ros: build
	ARDS_SETUP_EXTRAS=ros bash scripts/setup.sh >/dev/null
	ARDS_ARM_BRIDGE_LONG=1 $(VENV)/bin/pytest tests/test_arm_bridge_trial.py \
	  tests/hil/test_arm_bridge_ros.py -v -s $(PYTEST_ARGS)

# Whole campaigns of real (short) trials on the process pool and a Dask LocalCluster: a killed
# worker retried, a SIGKILLed client resumed. Minutes on a loaded 2-core host.
test-campaign: build
	ARDS_CAMPAIGN_RUN=1 $(VENV)/bin/pytest tests/test_campaign_run.py -v $(PYTEST_ARGS)

# The sensor-node image for QEMU's mps2-an385 (gcc-arm-none-eabi: ARDS_SETUP_EXTRAS=firmware
# bash scripts/setup.sh) in build/firmware, and its HIL test against the sampler (~20 s; the
# default `make test` runs it too when the toolchain and QEMU are there, and skips it otherwise).
firmware:
	$(MAKE) -C firmware_proto/board/mps2_an385

test-firmware: build
	bash scripts/setup.sh >/dev/null
	$(VENV)/bin/pytest -m firmware tests/hil/test_firmware_hil.py -v $(PYTEST_ARGS)

clean:
	rm -rf build out $(VENV)
