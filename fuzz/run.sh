#!/usr/bin/env bash
# Runs each fuzz target, one after another, for SECONDS (default 60) or RUNS executions
# (default 1,000,000), whichever comes first:
#   fuzz/run.sh [SECONDS] [TARGET ...]        e.g. fuzz/run.sh 600, or fuzz/run.sh 30 flo mot
# Needs a nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`). Each target starts
# from its seed corpus in crates/*/tests/fuzz_corpus/<target> (read only) and grows its own
# working corpus in fuzz/corpus/<target>; crashing inputs go to fuzz/artifacts/<target>/ and
# the log with the execution count to fuzz/logs/<target>.log. TIMEOUT=N sets the per-input
# time limit in seconds. Keep a crashing input by copying it into the seed corpus: the corpus
# tests (`cargo test`) then replay it.
# Builds with debug assertions and overflow checks (-a), as `cargo test` runs the code.
set -euo pipefail
seconds=${1:-60}
shift || true
runs=${RUNS:-1000000}
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
all=(flo mot image video_probe config manifest annotate_save)
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")
cd "$here"
status=0
for t in "${targets[@]}"; do
  case $t in
    flo | mot | image | video_probe) seeds=$root/crates/shimmer/tests/fuzz_corpus/$t ;;
    config | manifest | annotate_save) seeds=$root/crates/shimmer-cli/tests/fuzz_corpus/$t ;;
    *) echo "unknown target $t (known: ${all[*]})" >&2; exit 2 ;;
  esac
  # Per-input time limit: 10 s, but 60 s for images, whose largest valid inputs (a 43-byte
  # GIF of 32771 × 2049 px, timeout-9bfaf40e… in the image corpus) decode in under a second
  # in a normal build and take over 10 s under AddressSanitizer with debug assertions.
  timeout=${TIMEOUT:-10}
  [ "$t" != image ] || timeout=${TIMEOUT:-60}
  mkdir -p "corpus/$t" "artifacts/$t" logs
  echo "== $t: up to ${seconds}s or $runs runs"
  if ! cargo +nightly fuzz run -a "$t" "corpus/$t" "$seeds" -- \
      -max_total_time="$seconds" -runs="$runs" -timeout="$timeout" -rss_limit_mb=2048 \
      -artifact_prefix="artifacts/$t/" -print_final_stats=1 >"logs/$t.log" 2>&1; then
    echo "   $t FAILED: see fuzz/logs/$t.log and fuzz/artifacts/$t/" >&2
    status=1
  fi
  grep -E '^stat::number_of_executed_units|^stat::peak_rss_mb' "logs/$t.log" | sed 's/^/   /' || true
  grep -E '^#[0-9]+\s+DONE' "logs/$t.log" | tail -n 1 | sed 's/^/   /' || true
done
exit $status
