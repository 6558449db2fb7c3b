# A thin wrapper: `pip install .` (scikit-build-core) is the build; this only
# prepares the machine and the virtual environment and runs things.
VENV ?= .venv
PY := $(VENV)/bin/python
BUILD := build/cmake
JOBS ?= $(shell nproc)

.PHONY: setup build test test-asan fuzz demo bench clean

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

# The C++ tests under AddressSanitizer and UndefinedBehaviorSanitizer, in a build of their own.
ASAN := build/asan
SANITIZE := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all
test-asan: setup
	cmake -S . -B $(ASAN) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSWGRAPH_BUILD_TESTS=ON -DSWGRAPH_NATIVE_ARCH=OFF \
	  -DCMAKE_CXX_FLAGS="$(SANITIZE)" -DCMAKE_EXE_LINKER_FLAGS="$(SANITIZE)"
	cmake --build $(ASAN) -j $(JOBS) --target swgraph_tests
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 ctest --test-dir $(ASAN) --output-on-failure -j $(JOBS)

# Before a release: the graph fuzz of `make test` at 100,000 loaded mutants (4 seeds) and 15,000 run ones (3).
fuzz: build
	SWGRAPH_FUZZ_MUTANTS=25000 SWGRAPH_FUZZ_COMPUTED=5000 $(PY) -m pytest tests/python/test_fuzz.py

demo: build
	$(VENV)/bin/swgraph run graphs/astaire.yaml

bench: build
	$(PY) -m swgraph.bench engine

clean:
	rm -rf build $(VENV)
