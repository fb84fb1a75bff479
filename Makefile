# Everything a fresh machine needs is installed by these targets.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
export EGL_PLATFORM ?= surfaceless

.PHONY: setup system-deps venv serve test test-unit test-api test-container scenes bench fuzz soak clean

setup: system-deps venv

# Mesa's EGL (llvmpipe) for headless OpenGL, and Debian's Chromium for the viewer's and docs' page tests;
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

# Longer than the test run: API fuzzing with more cases, more mutations of the hostile scenes, and
# the scene loader under atheris for FUZZ_SECONDS.
FUZZ_SECONDS ?= 300
fuzz: setup
	FUZZ_MAX_EXAMPLES=300 FUZZ_TIMEOUT_S=1800 HOSTILE_MUTATIONS=40 \
	  $(PY) -m pytest -q -p no:cacheprovider api_tests/test_fuzz.py api_tests/test_hostile_scenes.py
	$(PY) bench/fuzz_loader.py --seconds $(FUZZ_SECONDS)

# 2000 mixed requests against one server and 200 engines created and destroyed, with growth figures.
soak: setup
	$(PY) bench/soak.py --requests 2000 --engines 200

clean:
	rm -rf $(VENV) test-artifacts .pytest_cache
