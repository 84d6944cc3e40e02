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

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) bench/delaunay.py

openapi: $(STAMP)
	$(PY) -m service.openapi_export openapi/openapi.json

clean:
	rm -rf build $(VENV) mesher_core/**/*.so mesher_core/**/*.c
