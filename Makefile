# Two commands do all the set-up on a fresh clone: `make serve` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
SOURCES := $(shell find mesher_core -name '*.pyx' -o -name '*.pxd') setup.py pyproject.toml
STAMP := $(VENV)/.frod-installed

.PHONY: install serve test bench openapi clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# Editable install: builds the Cython kernels in place and puts the `frod` command into .venv/bin.
$(STAMP): $(PY) $(SOURCES)
	$(PY) -m pip install --quiet -e '.[test,baseline,rq]'
	touch $(STAMP)

install: $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/frod serve --host 127.0.0.1 --port 8000

test: $(STAMP) solver-tools browser
	$(PY) -m pytest -q

# OpenFOAM's checkMesh and potentialFoam for tests/test_solver_outputs.py, from Debian's
# openfoam package (binaries in /usr/bin; the tests point WM_PROJECT_DIR at /usr/share/openfoam,
# which is all of its etc/bashrc they need). Needs root, as on the CI machine.
solver-tools:
	@command -v checkMesh >/dev/null 2>&1 || { apt-get update && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y openfoam; }

# Debian's Chromium for the browser tests of the web front end (tests/test_web_browser.py).
.PHONY: browser
browser:
	command -v chromium >/dev/null || (apt-get update && apt-get install -y chromium)

bench: $(STAMP)
	$(PY) bench/delaunay.py

openapi: $(STAMP)
	$(PY) -m service.openapi_export openapi/openapi.json

# Known vulnerabilities of the installed packages (pip-audit, against PyPI's advisories; needs
# the network). The project itself is an editable install, not on PyPI: skipped.
# AUDIT_FLAGS=--dry-run only lists what would be audited.
AUDIT_FLAGS ?=
.PHONY: audit
audit: $(STAMP)
	$(PY) -m pip_audit --version >/dev/null 2>&1 || $(PY) -m pip install --quiet pip-audit
	$(PY) -m pip_audit --skip-editable --progress-spinner off $(AUDIT_FLAGS)

clean:
	rm -rf build $(VENV) mesher_core/**/*.so mesher_core/**/*.c

# Builds the image with podman on a debootstrapped Debian base and runs it (minutes the first time).
.PHONY: test-container
test-container: $(STAMP)
	FROD_CONTAINER_TESTS=1 $(PY) -m pytest -q -m container tests/test_container.py

# Long fuzz run of tests/test_fuzz_mesher.py: 20 000 hypothesis examples (10 000 geometries meshed).
.PHONY: fuzz
fuzz: $(STAMP)
	HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q tests/test_fuzz_mesher.py --hypothesis-show-statistics

# Coverage-guided fuzzing (atheris) of the loader and of the whole mesher, FUZZ_SECONDS each.
# Findings are written to tests/fuzz/regressions/, which the test suite replays.
FUZZ_SECONDS ?= 120
FUZZ_FLAGS = -max_total_time=$(FUZZ_SECONDS) -timeout=20 -rss_limit_mb=2048 -print_final_stats=1
.PHONY: fuzz-atheris
fuzz-atheris: $(STAMP)
	$(PY) -c 'import atheris' 2>/dev/null || $(PY) -m pip install --quiet atheris
	mkdir -p .cache/fuzz/loader .cache/fuzz/mesher tests/fuzz/regressions
	$(PY) tests/fuzz/fuzz_loader.py $(FUZZ_FLAGS) -max_len=4096 \
		-artifact_prefix=tests/fuzz/regressions/loader- .cache/fuzz/loader tests/fuzz/corpus/loader
	$(PY) tests/fuzz/fuzz_mesher.py $(FUZZ_FLAGS) -max_len=512 \
		-artifact_prefix=tests/fuzz/regressions/mesher-raw- .cache/fuzz/mesher tests/fuzz/corpus/mesher
