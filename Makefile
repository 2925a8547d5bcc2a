# Entry points for users and CI. Every target installs missing Debian packages
# first (scripts/install-deps.sh is a no-op when everything is present).
BUILD_DIR ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

.PHONY: all deps build test sanitize fuzz demo clean

all: build

DEPS_FLAGS ?=

deps:
	bash scripts/install-deps.sh $(DEPS_FLAGS)

build: deps
	cmake -S . -B $(BUILD_DIR) -G Ninja -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS)
	cmake --build $(BUILD_DIR) -j $(JOBS)

# CI runs `make test`: it also builds and tests the LibTorch plug-ins.
test: DEPS_FLAGS += --torch
test: CMAKE_FLAGS += -DDENSESFM_WITH_TORCH=ON
test: build
	cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS)

# ASan + UBSan build of everything in build-asan, then all unit and CLI tests
# (scripts/ci-sanitize.sh; docs/RELIABILITY.md lists what it excludes and why).
SANITIZE_DIR ?= build-asan
sanitize: deps
	JOBS=$(JOBS) bash scripts/ci-sanitize.sh $(SANITIZE_DIR)

# libFuzzer targets (clang from Debian via --extra) built in build-fuzz, each run
# for FUZZ_SECONDS on a copy of its seed corpus; fails on any crash/leak/timeout.
FUZZ_DIR ?= build-fuzz
FUZZ_SECONDS ?= 60
# (install-deps.sh is called here, not through `deps`, so that `make sanitize fuzz`
# in one make run still gets clang.)
fuzz:
	bash scripts/install-deps.sh --extra
	JOBS=$(JOBS) bash scripts/run-fuzzers.sh $(FUZZ_SECONDS) $(FUZZ_DIR)

demo: build
	bash scripts/demo.sh $(BUILD_DIR)/densesfm

clean:
	rm -rf $(BUILD_DIR)
