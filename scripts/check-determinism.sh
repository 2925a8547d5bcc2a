#!/usr/bin/env bash
# Determinism checks: same seed => same bytes.
#   scripts/check-determinism.sh PROGRAM [--reconstruct]
# 1. `densesfm synth` twice with one seed (and with 1 vs 2 OpenMP threads): every
#    output file must be byte-identical.
# 2. With --reconstruct: `densesfm reconstruct` on a small synthetic scene, twice with
#    --threads 1 and once with --threads 2; every output file (sparse/*.bin,
#    sparse-txt/, points.ply, gaussians.ply, stages/) must be byte-identical; the
#    differing ones are listed. summary.json, stages/*/stage.json, logs and
#    report.html hold timings and are not compared. docs/RELIABILITY.md ("Determinism") says
#    what differs with 2 threads and why.
set -euo pipefail
prog="$(realpath "$1")"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "check-determinism.sh: $*" >&2; exit 1; }

synth() {  # synth OUTPUT THREADS
  OMP_NUM_THREADS="$2" "$prog" synth --output "$1" --num-images 4 --width 96 --height 72 \
    --focal-length 90 --num-gt-points 500 --noise 3 --seed 11 >/dev/null
}
synth "$tmp/s1" 1
synth "$tmp/s2" 1
synth "$tmp/s3" 2
diff -r "$tmp/s1" "$tmp/s2" >/dev/null || fail "synth: two runs with one seed differ"
diff -r "$tmp/s1" "$tmp/s3" >/dev/null || fail "synth: 1 and 2 threads differ"
echo "synth: identical ($(find "$tmp/s1" -type f | wc -l) files)"

if [ "${2:-}" = "--reconstruct" ]; then
  # 320x240 so that every pair passes the matcher's geometry gate (160x120 views
  # keep too few SIFT matches); 500 Gaussian-splatting iterations with
  # densification run every part of the training.
  OMP_NUM_THREADS=2 "$prog" synth --output "$tmp/scene" --num-images 5 --width 320 --height 240 \
    --orbit-arc 40 --supersampling 1 --num-gt-points 0 --seed 3 >/dev/null 2>&1
  cat >"$tmp/config.json" <<'JSON'
{"gaussians": {"num_iterations": 500, "densify_from": 100, "densify_interval": 100,
               "densify_until": 400, "position_lr_max_steps": 500}}
JSON
  run() {  # run OUTPUT THREADS
    local start=$SECONDS
    "$prog" reconstruct --images "$tmp/scene/images" --output "$1" --threads "$2" --seed 1 \
      --config "$tmp/config.json" >"$1.log" 2>&1 ||
      { cat "$1.log" >&2; fail "reconstruct --threads $2 failed"; }
    echo "reconstruct --threads $2: $((SECONDS - start)) s, $(grep -o 'registered [0-9]* of [0-9]* images' "$1.log")"
  }
  run "$tmp/r1" 1
  run "$tmp/r2" 1
  run "$tmp/r3" 2
  # Every output but the files that hold timings, peak memory or paths.
  status=0
  while IFS= read -r f; do
    case "$f" in summary.json | report.html | logs/* | *.log | */stage.json) continue ;; esac
    for other in r2 r3; do
      [ -e "$tmp/$other/$f" ] || { echo "reconstruct: $f missing in $other"; status=1; continue; }
      cmp -s "$tmp/r1/$f" "$tmp/$other/$f" ||
        { echo "reconstruct: $f differs (r1 = 1 thread vs $other = $([ "$other" = r2 ] && echo 1 || echo 2) threads)"; status=1; }
    done
  done < <(cd "$tmp/r1" && find . -type f | sed 's|^\./||' | sort)
  for f in sparse/cameras.bin sparse/images.bin sparse/points3D.bin points.ply gaussians.ply; do
    [ -s "$tmp/r1/$f" ] || fail "reconstruct: missing $f"
  done
  if [ "$status" -ne 0 ]; then
    trap - EXIT  # Keep the runs for inspection.
    fail "reconstruct: outputs differ (listed above; runs kept in $tmp)"
  fi
  echo "reconstruct: every output file identical with 1 and 2 threads (timing files excepted)"
fi
