# Entry points for users and CI. Every target installs missing Debian packages
# first (scripts/install-deps.sh is a no-op when everything is present).
BUILD_DIR ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

.PHONY: all deps build test demo clean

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

demo: build
	bash scripts/demo.sh $(BUILD_DIR)/densesfm

clean:
	rm -rf $(BUILD_DIR)
