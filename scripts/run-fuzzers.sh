#!/usr/bin/env bash
# Runs every libFuzzer target for SECONDS each on a copy of its seed corpus.
#   scripts/run-fuzzers.sh [SECONDS] [FUZZ_BUILD_DIR]     (defaults: 60, build-fuzz)
# Environment: FUZZ_BUILD=0 skips the configure + build step, FUZZERS picks a
# space-separated subset, FUZZ_OUT is the work dir (default BUILD/fuzz-out).
# Prints executions per target; exits 1 if any target found a crash, leak, timeout or
# out-of-memory input (reproducer: FUZZ_OUT/<target>/crash-*; rerun it as
# `BUILD/fuzz/<target> FILE`).
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
seconds="${1:-60}"
build_dir="${2:-$root/build-fuzz}"
out="${FUZZ_OUT:-$build_dir/fuzz-out}"
# Configures and builds the fuzzers first unless FUZZ_BUILD=0 (needs clang:
# scripts/install-deps.sh --extra). JOBS sets the build parallelism.
if [ "${FUZZ_BUILD:-1}" != 0 ]; then
  cmake -S "$root" -B "$build_dir" -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DDENSESFM_FUZZ=ON \
    -DDENSESFM_BUILD_TESTS=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" >/dev/null || exit 2
  targets="fuzzers-core"
  # Listed into a variable first: `grep -q` on the pipe would end ninja early and,
  # with pipefail, fail the test.
  known_targets="$(ninja -C "$build_dir" -t targets all 2>/dev/null)"
  for extra in fuzz_pipeline_config; do
    if grep -q "^$extra:" <<<"$known_targets"; then
      targets="$targets $extra"
    fi
  done
  # shellcheck disable=SC2086
  cmake --build "$build_dir" -j "${JOBS:-$(nproc)}" --target $targets || exit 2
fi
fuzzers="${FUZZERS:-$(cd "$build_dir/fuzz" 2>/dev/null && ls fuzz_* 2>/dev/null | tr '\n' ' ')}"
if [ -z "${fuzzers// /}" ]; then
  echo "run-fuzzers.sh: no fuzz_* programs in $build_dir/fuzz (build them first)" >&2
  exit 2
fi

# The targets write each input to a scratch file; RAM-backed is faster.
if [ -z "${TMPDIR:-}" ] && [ -d /dev/shm ] && [ -w /dev/shm ]; then export TMPDIR=/dev/shm; fi
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:allocator_may_return_null=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
status=0
total=0
printf '%-24s %12s %8s %6s %s\n' target executions exec/s cov result
for name in $fuzzers; do
  bin="$build_dir/fuzz/$name"
  [ -x "$bin" ] || { echo "run-fuzzers.sh: $bin missing" >&2; status=1; continue; }
  work="$out/$name"
  rm -rf "$work"
  mkdir -p "$work/corpus"
  # New inputs go to the work copy: the committed seed corpus stays small.
  cp "$root/fuzz/corpus/$name"/* "$work/corpus/" 2>/dev/null || true
  # Seeds are < 1 KB; 64 KB leaves room for growth without slow huge inputs.
  # -close_fd_mask=1 silences the readers' log lines on stdout.
  # A fixed seed (FUZZ_SEED) makes CI runs repeatable up to the time limit.
  "$bin" -seed="${FUZZ_SEED:-1}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
    -close_fd_mask=1 -print_final_stats=1 -artifact_prefix="$work/" "$work/corpus" \
    >"$work/log" 2>&1
  rc=$?
  execs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$work/log" | grep -o '[0-9]*$' | tail -1)"
  rate="$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$work/log" | grep -o '[0-9]*$' | tail -1)"
  cov="$(grep -o 'cov: [0-9]*' "$work/log" | tail -1 | grep -o '[0-9]*')"
  result=ok
  if [ "$rc" -ne 0 ] || ls "$work"/crash-* "$work"/leak-* "$work"/timeout-* "$work"/oom-* >/dev/null 2>&1; then
    result="FINDING (rc $rc, see $work/log)"
    status=1
  fi
  total=$((total + ${execs:-0}))
  printf '%-24s %12s %8s %6s %s\n' "$name" "${execs:-?}" "${rate:-?}" "${cov:-?}" "$result"
done
echo "total executions: $total"
exit $status
