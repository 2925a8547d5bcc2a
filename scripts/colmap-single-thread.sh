#!/usr/bin/env bash
# Runs colmap with the value of every *.num_threads argument replaced by 1.
# Used to tell COLMAP's thread-dependent results from densesfm's own:
#   DENSESFM_COLMAP=$PWD/scripts/colmap-single-thread.sh scripts/check-determinism.sh build/densesfm --reconstruct
set -euo pipefail
args=()
force_one=0
for arg in "$@"; do
  if [ "$force_one" = 1 ]; then args+=("1"); force_one=0; continue; fi
  case "$arg" in *num_threads) force_one=1 ;; esac
  args+=("$arg")
done
exec "${COLMAP:-colmap}" "${args[@]}"
