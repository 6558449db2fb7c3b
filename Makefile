# A thin wrapper: `pip install .` (scikit-build-core) is the build; this only
# prepares the machine and the virtual environment and runs things.
VENV ?= .venv
PY := $(VENV)/bin/python
BUILD := build/cmake
JOBS ?= $(shell nproc)

.PHONY: setup build test test-cpp test-python demo bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.txt requirements-nodeps.txt scripts/setup-system.sh
	bash scripts/setup-system.sh
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps -r requirements-nodeps.txt
	touch $@

build: setup
	CMAKE_BUILD_PARALLEL_LEVEL=$(JOBS) $(PY) -m pip install -q --no-build-isolation --no-deps \
	  -Cbuild-dir=$(BUILD) -Ccmake.define.SWGRAPH_BUILD_TESTS=ON .

test: build
	ctest --test-dir $(BUILD) --output-on-failure
	$(PY) -m pytest tests/python

demo: build
	$(VENV)/bin/swgraph run graphs/astaire.yaml

bench: build
	$(PY) -m swgraph.bench engine

clean:
	rm -rf build $(VENV)
