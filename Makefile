# Everything a fresh machine needs is installed by these targets.
PYTHON ?= python3
VENV   := .venv
ENGINES := .engines
PY     := $(VENV)/bin/python
# uv (pinned with hashes in requirements-uv.txt) in a venv of its own; it installs the rest from uv.lock.
TOOLS  := .tools
export UV := $(abspath $(TOOLS))/bin/uv
export UV_PYTHON_DOWNLOADS := never
export EGL_PLATFORM ?= surfaceless

.PHONY: setup system-deps venv lock wheel serve lint test test-unit test-api test-container scenes bench fuzz soak clean

setup: system-deps venv

# Debian packages the two commands need: Mesa's EGL (llvmpipe) for headless OpenGL, Chromium for the
# viewer's and docs' page tests, libatomic for Playwright's driver and the X libraries bpy links
# (libgl1 too). Only the missing ones are installed.
SYSTEM_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1 chromium libatomic1 \
  libx11-6 libxext6 libxrender1 libxfixes3 libxi6 libxkbcommon0 libsm6
system-deps:
	@missing=$$(for package in $(SYSTEM_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$package 2>/dev/null | grep -q 'install ok installed' || echo $$package; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing" $$missing; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; fi
	@command -v npm >/dev/null || { echo "installing nodejs npm"; apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nodejs npm; }

$(UV): requirements-uv.txt
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/pip install -q --disable-pip-version-check --require-hashes -r requirements-uv.txt
	touch $@

# The virtualenv is exactly uv.lock (with the dev and ray extras and the build group); the project
# itself is installed editable. .engines holds the lock's engines group (bpy, for the Blender preset's
# test; it pins its own numpy, so it gets a venv of its own).
venv: $(VENV)/.installed node_modules/.installed
$(VENV)/.installed: uv.lock pyproject.toml $(UV)
	$(UV) sync --frozen --extra dev --extra ray --python $(PYTHON)
	UV_PROJECT_ENVIRONMENT=$(ENGINES) $(UV) sync --frozen --no-install-project --only-group engines --python $(PYTHON)
	touch $@

# The JavaScript packages the tests load in Chromium (three.js), exactly package-lock.json.
node_modules/.installed: package.json package-lock.json
	npm ci --no-audit --no-fund
	touch $@

# The one way dependencies change: every package (and uv itself) to the newest version the ranges in
# pyproject.toml allow, then the whole suite on the new lock.
lock: $(UV)
	echo uv | $(UV) pip compile --quiet --generate-hashes --upgrade --no-header - -o requirements-uv.txt
	$(UV) lock --upgrade
	$(MAKE) test

# dist/probe_render-VERSION-py3-none-any.whl, built by the locked setuptools of the venv.
wheel: venv
	$(UV) build --wheel --no-build-isolation --python $(PY) --out-dir dist

scenes: venv
	$(PY) service/bundled_scenes/make_scenes.py

serve: setup
	$(PY) -m service

# ruff and mypy as configured in pyproject.toml (tests/test_lint.py runs them too).
lint: setup
	$(VENV)/bin/ruff check renderer service tests api_tests bench
	$(VENV)/bin/mypy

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
	rm -rf $(VENV) $(ENGINES) $(TOOLS) dist test-artifacts .pytest_cache
