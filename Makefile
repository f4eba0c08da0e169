# dpl: `make demo` records scripted demonstrations and runs the pipeline on them, `make test` the fast tests.
# Both create .venv, install the Debian libraries for offscreen MuJoCo rendering
# when missing, the CPU build of torch and the package itself.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.dpl-installed
# Debian packages: offscreen GL for MuJoCo, and hdf5-tools (h5dump: the test that HDF5 1.10 reads our files)
SYSTEM_PACKAGES := libegl1 libopengl0 libgl1-mesa-dri libosmesa6 hdf5-tools
DEMO_DIR := out/demo

export MUJOCO_GL ?= egl

.PHONY: demo test test-slow bench lint system-libs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

system-libs:
	@if ! dpkg -s $(SYSTEM_PACKAGES) >/dev/null 2>&1; then \
		echo "installing system packages: $(SYSTEM_PACKAGES)"; \
		if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
		$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $(SYSTEM_PACKAGES); \
	fi

# torch first, pinned, so that nothing later pulls a multi-GB CUDA build.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev]'
	$(BIN)/pip check
	touch $(STAMP)

# Scripted demonstrations of every task (headless), then what a user does with them, then the quickest
# of the three reproductions (paper 002's, --quick: about a minute; measured in the README's Set-up).
demo: system-libs $(STAMP)
	rm -rf $(DEMO_DIR)
	for task in towel stack handover; do \
		DPL_DATA=$(DEMO_DIR)/data $(BIN)/dpl record --task $$task --device script --episodes 2 --headless || exit 1; \
		$(BIN)/dpl view $(DEMO_DIR)/data/$$task/episodes/episode_000000.h5 --out $(DEMO_DIR)/$$task.png || exit 1; \
	done
	$(BIN)/dpl info $(DEMO_DIR)/data/towel
	$(BIN)/dpl convert $(DEMO_DIR)/data/towel --to mcap --out $(DEMO_DIR)/towel_mcap
	$(BIN)/dpl convert $(DEMO_DIR)/towel_mcap --to hdf5 --out $(DEMO_DIR)/towel_from_mcap
	$(BIN)/dpl convert $(DEMO_DIR)/data/stack --to robomimic --out $(DEMO_DIR)/stack_robomimic.hdf5
	$(BIN)/dpl info $(DEMO_DIR)/towel_from_mcap
	$(BIN)/dpl reproduce lstm --quick --out $(DEMO_DIR)/reproduce-lstm

test: system-libs $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: system-libs $(STAMP)
	$(BIN)/python -m pytest -q -m slow

bench: system-libs $(STAMP)
	$(BIN)/python bench/io.py
	$(BIN)/python bench/scenes.py
	$(BIN)/python bench/record.py
	$(BIN)/python bench/viewer.py
	$(BIN)/python bench/augment.py
	$(BIN)/python bench/train.py --steps 150
	$(BIN)/python bench/train_ssarnn.py
	$(BIN)/python -m bench.eval

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) out .pytest_cache
