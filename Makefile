# Two commands do all the set-up on a fresh clone: `make serve` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
SOURCES := $(shell find mesher_core -name '*.pyx' -o -name '*.pxd') setup.py pyproject.toml
STAMP := $(VENV)/.frod-installed

.PHONY: install serve test bench openapi clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip setuptools

# Editable install: builds the Cython kernels in place and puts the `frod` command into .venv/bin.
$(STAMP): $(PY) $(SOURCES)
	$(PY) -m pip install --quiet -e '.[test,baseline,rq]'
	touch $(STAMP)

install: $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/frod serve --host 127.0.0.1 --port 8000

test: $(STAMP) solver-tools browser
	$(PY) -m pytest -q

# Debian packages some tests use, installed where this can be done (root, with apt-get, as on
# the CI machine). Elsewhere (a user's machine without root, or not Debian) the tests that need
# them skip, and this says so instead of failing `make test`.
APT_INSTALL = if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y $(1); \
	else echo "note: $(1) not installed (needs root and apt-get): $(2) skip"; fi

# OpenFOAM's checkMesh and potentialFoam for tests/test_solver_outputs.py, from Debian's
# openfoam package (binaries in /usr/bin; the tests point WM_PROJECT_DIR at /usr/share/openfoam,
# which is all of its etc/bashrc they need).
.PHONY: solver-tools
solver-tools:
	@command -v checkMesh >/dev/null 2>&1 || { $(call APT_INSTALL,openfoam,the OpenFOAM tests); }

# Debian's Chromium for the browser tests of the web front end (tests/test_web_browser.py).
.PHONY: browser
browser:
	@command -v chromium >/dev/null 2>&1 || { $(call APT_INSTALL,chromium,the browser tests); }

bench: $(STAMP)
	$(PY) bench/delaunay.py

openapi: $(STAMP)
	$(PY) -m service.openapi_export openapi/openapi.json

# Known vulnerabilities of the installed packages (pip-audit, against PyPI's advisories; needs
# the network). tools/pypi_audit.py runs pip-audit and, where the index serves no per-version
# JSON (pip-audit then skips everything as "not found on PyPI"), audits each package installed
# at its latest release from its project JSON and lists the rest as not audited. Fails on any
# known vulnerability; AUDIT_FLAGS=--require-all also fails when a package could not be
# audited. The project itself is an editable install, not on PyPI: skipped.
AUDIT_FLAGS ?=
.PHONY: audit
audit: $(STAMP)
	$(PY) -m pip_audit --version >/dev/null 2>&1 || $(PY) -m pip install --quiet pip-audit
	$(PY) tools/pypi_audit.py $(AUDIT_FLAGS)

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

# Coverage-guided fuzzing (atheris) of the loader, of the CDT kernel on its own (programs of
# segments, insertions, removals, moves and protected cells, checked exactly) and of the whole
# mesher, FUZZ_SECONDS each.
# The Cython kernels are built a second time, with clang, sancov edge counters
# (-fsanitize=fuzzer-no-link) and AddressSanitizer + UBSan, into FUZZ_BUILD (the package's .py
# files beside them); the fuzzers import that copy (PYTHONPATH) with atheris's libFuzzer+ASan
# runtime preloaded, so libFuzzer steers by the kernels' branches too. The in-place gcc build
# that `make test` uses is left alone. atheris is built from source against the same clang
# (the wheels have no asan_with_fuzzer.so). Needs root and the apt mirror for clang when it
# is missing, as `make test` does for its tools.
# Findings are written to tests/fuzz/regressions/, which the test suite replays.
FUZZ_SECONDS ?= 120
FUZZ_CC ?= clang
FUZZ_BUILD ?= .cache/fuzz/build
FUZZ_SANITIZE ?= address,undefined
FUZZ_CFLAGS = -fsanitize=$(FUZZ_SANITIZE),fuzzer-no-link -fno-omit-frame-pointer -g
FUZZ_FLAGS = -max_total_time=$(FUZZ_SECONDS) -timeout=20 -rss_limit_mb=3072 -print_final_stats=1
FUZZ_RUN = PYTHONPATH=$(FUZZ_BUILD)/lib \
	LD_PRELOAD="$$($(PY) -c 'import atheris; print(atheris.path())')/asan_with_fuzzer.so" \
	ASAN_OPTIONS=detect_leaks=0:allocator_may_return_null=1:handle_abort=1 \
	UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 $(PY)
.PHONY: fuzz-atheris fuzz-build
fuzz-build: $(STAMP)
	command -v $(FUZZ_CC) >/dev/null || (apt-get update && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y clang)
	$(PY) -c 'import atheris, os, sys; sys.exit(not os.path.exists(os.path.join(atheris.path(), "asan_with_fuzzer.so")))' \
		2>/dev/null || CLANG_BIN="$$(command -v $(FUZZ_CC))" $(PY) -m pip install --quiet \
		--force-reinstall --no-binary atheris 'atheris>=3.0'
	CC=$(FUZZ_CC) LDSHARED="$(FUZZ_CC) -shared" CFLAGS="$(FUZZ_CFLAGS)" LDFLAGS="$(FUZZ_CFLAGS)" \
		$(PY) setup.py --quiet build --build-base $(FUZZ_BUILD)/tmp --build-lib $(FUZZ_BUILD)/lib
	nm -D $(FUZZ_BUILD)/lib/mesher_core/kernel/_cdt_cy.*.so | grep -q __sanitizer_cov_8bit_counters_init

fuzz-atheris: fuzz-build
	mkdir -p .cache/fuzz/loader .cache/fuzz/cdt .cache/fuzz/mesher tests/fuzz/regressions
	$(FUZZ_RUN) tests/fuzz/fuzz_loader.py $(FUZZ_FLAGS) -max_len=4096 \
		-artifact_prefix=tests/fuzz/regressions/loader- .cache/fuzz/loader tests/fuzz/corpus/loader
	$(FUZZ_RUN) tests/fuzz/fuzz_cdt.py $(FUZZ_FLAGS) -max_len=1024 \
		-artifact_prefix=tests/fuzz/regressions/cdt- .cache/fuzz/cdt tests/fuzz/corpus/cdt
	$(FUZZ_RUN) tests/fuzz/fuzz_mesher.py $(FUZZ_FLAGS) -max_len=512 \
		-artifact_prefix=tests/fuzz/regressions/mesher-raw- .cache/fuzz/mesher tests/fuzz/corpus/mesher
