# Everything a fresh machine needs is installed by these targets.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
export EGL_PLATFORM ?= surfaceless

.PHONY: setup system-deps venv serve test test-unit test-api test-container scenes bench clean

setup: system-deps venv

# Mesa's EGL (llvmpipe) for headless OpenGL, and Debian's Chromium for the viewer's page tests;
# each skipped when already present.
system-deps:
	@if ! ldconfig -p | grep -q libEGL_mesa; then \
	  apt-get update -qq && apt-get install -y -qq --no-install-recommends \
	    libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1 ; fi
	@if [ ! -x /usr/bin/chromium ]; then \
	  apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium ; fi

venv: $(VENV)/.installed
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,ray]'
	touch $@

scenes: venv
	$(PY) scenes/make_scenes.py

serve: setup
	$(PY) -m service

# Every test: renderer unit tests, API tests against a local server, then the container tests.
test: setup
	$(PY) -m pytest -q -p no:cacheprovider tests api_tests
	bash docker/container_tests.sh

test-unit: setup
	$(PY) -m pytest -q -p no:cacheprovider tests

test-api: setup
	$(PY) -m pytest -q -p no:cacheprovider api_tests

test-container: setup
	bash docker/container_tests.sh

clean:
	rm -rf $(VENV) test-artifacts .pytest_cache
