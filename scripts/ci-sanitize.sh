#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build and test run.
#   scripts/ci-sanitize.sh [BUILD_DIR]      (default build-asan)
# Environment: JOBS (build/test parallelism, default nproc), TARGETS (space-separated
# ninja targets, default all), CTEST_ARGS (extra ctest arguments, e.g. -R io_test).
# Any sanitizer report aborts the process, so the test fails (see docs/RELIABILITY.md).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build_dir="${1:-$root/build-asan}"
jobs="${JOBS:-$(nproc)}"

# -O1 keeps ASan reports precise and the build and tests reasonably fast; -g1 is
# enough for symbolised stack traces and keeps the objects small. GCC 12 with
# -fsanitize=address gives false -Wmaybe-uninitialized errors inside libstdc++'s
# <regex> (GCC documents that sanitizers can cause such warnings).
extra_flags=""
if "${CXX:-c++}" --version 2>/dev/null | grep -q "Free Software Foundation"; then
  extra_flags="-Wno-maybe-uninitialized"
fi
cmake -S "$root" -B "$build_dir" -G Ninja \
  -DDENSESFM_SANITIZE=ON \
  -DCMAKE_CXX_FLAGS="$extra_flags" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
  -DDENSESFM_BUILD_TESTS=ON >/dev/null
# shellcheck disable=SC2086  # TARGETS is a word list on purpose.
cmake --build "$build_dir" -j "$jobs" ${TARGETS:+--target $TARGETS}

# Suppressions live here so that the justification sits next to each entry
# (docs/RELIABILITY.md explains them); written into the build dir per run.
supp="$build_dir/sanitizer"
mkdir -p "$supp"
cat >"$supp/lsan.supp" <<'SUPP'
SUPP
cat >"$supp/ubsan.supp" <<'SUPP'
SUPP
export ASAN_OPTIONS="halt_on_error=1:abort_on_error=1:detect_leaks=1:strict_init_order=1:check_initialization_order=1:detect_stack_use_after_return=0:allocator_may_return_null=0"
export UBSAN_OPTIONS="halt_on_error=1:abort_on_error=1:print_stacktrace=1:suppressions=$supp/ubsan.supp"
export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
# OpenMP spin-waiting threads make ASan runs much slower on shared cores.
export OMP_WAIT_POLICY=passive

# Tests excluded under ASan, with the reason (keep this list short):
# - GeneratesDefaultSceneQuickly asserts a CPU-time budget (2 s); ASan's
#   instrumentation makes it ~4x slower (9 s measured), which says nothing
#   about memory safety. It still runs in the Release suite.
# - slurm.pipeline runs the program inside Slurm jobs; the sharding code it
#   drives (pairs, match --shard, track chunks) runs under ASan in
#   cli.match_shards and refinement_test, and the daemons and repeated
#   reconstructions would add minutes. It runs in the Release suite.
exclude="${CTEST_EXCLUDE-SyntheticScene\.GeneratesDefaultSceneQuickly|^slurm\.}"
cd "$build_dir"
# reconstruct_test takes ~440 s under ASan on 2 cores, so the per-test limit is
# well above the Release suite's.
# shellcheck disable=SC2086
ctest --output-on-failure -j "$jobs" --timeout 1500 ${exclude:+-E "$exclude"} ${CTEST_ARGS:-}
