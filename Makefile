# vaserender: `make demo` runs the pipeline on an embedded default, `make test` the suite.
# Both set the project up first (`make setup`) when needed.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-complete
# Debian packages: the LLVM that Dr.Jit 1.5 needs (Debian 12's default 14/15 fail),
# Chromium for the web survey's browser test, PrusaSlicer to check that printable
# meshes slice.
SYSTEM_PACKAGES := libllvm19 chromium prusa-slicer
APT := $(shell [ "$$(id -u)" = 0 ] && echo apt-get || echo sudo apt-get)

.PHONY: setup system test test-fast demo lock blender clean-venv

setup: $(STAMP)

$(STAMP): pyproject.toml requirements.lock Makefile
	$(MAKE) system
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade "pip==26.3"
	$(BIN)/pip install --quiet -c requirements.lock -e ".[test]"
	$(BIN)/vaserender doctor
	touch $(STAMP)

system:
	@missing=""; for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
		echo "installing Debian packages:$$missing"; \
		$(APT) update -qq && DEBIAN_FRONTEND=noninteractive $(APT) install -y -qq $$missing; \
	fi

test: setup
	$(BIN)/pytest -q

# Without the tests marked slow (the slicer).
test-fast: setup
	$(BIN)/pytest -q -m "not slow"

demo: setup
	$(BIN)/vaserender demo -o outputs/demo

# Re-pin every installed package after changing dependencies in pyproject.toml.
lock: setup
	$(BIN)/pip freeze --exclude-editable --exclude vaserender > requirements.lock

# Optional: Blender Cycles for `vaserender bench render --blender .venv-blender/bin/python`.
BLENDER_VENV := .venv-blender

blender: $(BLENDER_VENV)/.setup-complete

$(BLENDER_VENV)/.setup-complete: bench-blender.lock
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else "make blender: bpy 5.0 needs Python 3.11; run it with PYTHON=python3.11")'
	$(PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/pip install --quiet --upgrade "pip==26.3"
	$(BLENDER_VENV)/bin/pip install --quiet -r bench-blender.lock
	$(BLENDER_VENV)/bin/python -c "import bpy; print('Blender', bpy.app.version_string)"
	touch $@

clean-venv:
	rm -rf $(VENV) $(BLENDER_VENV)
