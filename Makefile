# Everything a fresh Debian/Ubuntu machine with Python >= 3.11 and a C++ compiler needs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup demo test fuzz bench lock clean

# Every install takes its versions from constraints.txt (the same numeric libraries give the
# same files byte for byte; `make lock` rewrites it from .venv).
PIP := $(BIN)/python -m pip install --quiet -c constraints.txt

# visilibity is an sdist whose build needs SWIG: take swig from PyPI into the venv and build
# visilibity without build isolation so that it finds it on PATH.
$(STAMP): pyproject.toml constraints.txt Makefile
	$(PYTHON) -m venv $(VENV)
	$(PIP) --upgrade pip
	$(PIP) swig setuptools wheel
	PATH="$(abspath $(BIN)):$$PATH" $(PIP) --no-build-isolation "visilibity>=1.0.10"
	$(PIP) -e ".[test]"
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/swathwing inspect examples/farm-u-pond.geojson
	$(BIN)/swathwing plan examples/farm-u-pond.geojson -o out

test: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy geo planner
	$(BIN)/python -m pytest
	$(BIN)/python tests/bench/bench_planner.py --check
	$(BIN)/python tests/bench/tables.py --ci

# The property tests on new random fields (`make test` draws the same ones every run), a few
# rounds; a failure prints the example to add to the test's @example list.
FUZZ_ROUNDS ?= 5
fuzz: setup
	for i in $$(seq $(FUZZ_ROUNDS)); do \
		$(BIN)/python -m pytest -q -x --hypothesis-profile=fuzz $$(grep -l "@given" -r tests) || exit 1; \
	done

bench: setup
	$(BIN)/python tests/bench/tables.py

# After raising a version in .venv and a passing `make test`: pin what .venv holds.
lock: setup
	{ grep '^#' constraints.txt; $(BIN)/python -m pip freeze --all --exclude-editable | \
		grep -v '^#' | sort -f; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

clean:
	rm -rf $(VENV) out .pytest_cache
