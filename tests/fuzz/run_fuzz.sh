#!/usr/bin/env bash
# Builds one fuzz target with clang (libFuzzer + ASan + UBSan) and runs it.
#
# usage: tests/fuzz/run_fuzz.sh TARGET [SECONDS] [BUILD_DIR]
#        tests/fuzz/run_fuzz.sh TARGET --self-test [BUILD_DIR]
#   TARGET     parquet_reader (the Parquet reader) | serve_request (the policy server's request
#              decoding); TARGET_fuzz.cc here, seed corpus in corpus/<corpus dir>/
#   SECONDS    how long to fuzz (default 60)
#   BUILD_DIR  where to build (default build/fuzz)
# Exit 0: no crash found; 1: a crash, leak, escaped exception, timeout or out-of-memory (the
# reproducer is in BUILD_DIR/crash-*, leak-*, timeout-* or oom-*); 77: clang or libFuzzer is not
# installed (CTest reports the test as skipped). 77 is also libFuzzer's default exit code for
# leaks and deadly signals (an escaped exception aborts), so every run passes -error_exitcode=1
# and -timeout_exitcode=1: a finding can never read as "skipped". (libFuzzer's out-of-memory exit
# is 71 and has no flag; it is a failure as it is.)
#
# --self-test runs the already-built fuzzer (built here only if missing: same sources, same
# flags) briefly with each bug planted by the target (FLUXVLA_FUZZ_PLANT, see
# fuzz_plant.h) and fails unless each run exits 1 with the expected report, and a run
# without a plant exits 0. About 2 s.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
target=${1:?usage: run_fuzz.sh TARGET [SECONDS|--self-test] [BUILD_DIR]}
shift
case "$target" in
  parquet_reader)
    corpus_dir=parquet
    self_test_seed=seed_dict_v1.parquet
    sources=("$root"/src/fluxvla/io/parquet/{compression,encoding,metadata,reader,schema,thrift_compact}.cc
             "$root"/src/fluxvla/core/{array,check,dtype,text}.cc)
    libs=(-lsnappy -lzstd -lz -lfmt)
    max_len=65536 ;;
  serve_request)
    corpus_dir=serve_request
    self_test_seed=v1_predict.msgpack
    sources=("$root"/src/fluxvla/serve/{protocol,wire_codec}.cc
             "$root"/src/fluxvla/io/{npy,jpeg,mapped_file,atomic_file_writer}.cc
             "$root"/src/fluxvla/runtime/policy.cc
             "$root"/src/fluxvla/core/{array,check,dtype,text,sample,logging,thread_pool,timing}.cc)
    libs=(-lturbojpeg -lspdlog -lfmt)
    max_len=65536 ;;
  *) echo "run_fuzz.sh: unknown target '$target' (parquet_reader | serve_request)"; exit 2 ;;
esac
sources=("$root/tests/fuzz/${target}_fuzz.cc" "${sources[@]}")
if [ "${1:-}" = "--self-test" ]; then
  self_test=1
  out=${2:-$root/build/fuzz}
else
  self_test=0
  seconds=${1:-60}
  out=${2:-$root/build/fuzz}
fi
cxx=$(command -v clang++-14 || command -v clang++ || true)
if [ -z "$cxx" ]; then
  echo "clang++ not found: install clang-14 and libclang-rt-14-dev (scripts/bootstrap does)"; exit 77
fi
out=$(mkdir -p "$out" && cd "$out" && pwd)
bin="$out/${target}_fuzz"
corpus="$out/corpus_$target"
mkdir -p "$corpus"
# Every run, fuzzing or self-test, uses these flags (see the exit codes above).
fuzz_flags=(-error_exitcode=1 -timeout_exitcode=1 -rss_limit_mb=2048 -max_len=$max_len -timeout=10)
export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1

build() {
  newest=$(ls -t "${sources[@]}" | head -1)
  if [ ! -x "$bin" ] || [ "$newest" -nt "$bin" ]; then
    echo "building $bin"
    if ! "$cxx" -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
        -I"$root/src" "${sources[@]}" "${libs[@]}" -o "$bin.tmp" 2>"$out/build_$target.log"; then
      if grep -q "fuzzer" "$out/build_$target.log"; then
        echo "libFuzzer runtime missing (libclang-rt-14-dev):"; tail -3 "$out/build_$target.log"; exit 77
      fi
      cat "$out/build_$target.log"; exit 1
    fi
    mv "$bin.tmp" "$bin"
  fi
}

# run_plant PLANT EXPECTED_RC NEEDLE: a short fuzzing run with PLANT set must exit EXPECTED_RC and,
# for a failure, print NEEDLE (so it failed for the planted reason). Artifacts go to a scratch dir.
run_plant() {
  local plant=$1 want=$2 needle=$3 scratch rc=0
  scratch=$(mktemp -d)
  mkdir "$scratch/corpus"
  cp "$root/tests/fuzz/corpus/$corpus_dir/$self_test_seed" "$scratch/corpus/"
  FLUXVLA_FUZZ_PLANT=$plant "$bin" "${fuzz_flags[@]}" -runs=200 -artifact_prefix="$scratch/" \
    "$scratch/corpus" >"$scratch/log" 2>&1 || rc=$?
  local ok=1
  [ "$rc" = "$want" ] || ok=0
  if [ -n "$needle" ] && ! grep -q "$needle" "$scratch/log"; then ok=0; fi
  if [ "$ok" = 1 ]; then
    echo "self-test: plant '${plant:-none}': exit $rc as expected${needle:+ (\"$needle\")}"
  else
    echo "self-test FAILED: plant '${plant:-none}': exit $rc, expected $want${needle:+ with \"$needle\"}:"
    tail -20 "$scratch/log"
  fi
  rm -rf "$scratch"
  [ "$ok" = 1 ]
}

exec 9>"$out/.build_$target.lock"
flock 9
build
flock -u 9

if [ "$self_test" = 1 ]; then
  status=0
  run_plant "" 0 "" || status=1
  run_plant leak 1 "ERROR: LeakSanitizer: detected memory leaks" || status=1
  run_plant foreign_exception 1 "planted foreign exception" || status=1
  exit $status
fi

cp -n "$root/tests/fuzz/corpus/$corpus_dir"/* "$corpus/" 2>/dev/null || true
echo "fuzzing $target for ${seconds}s (corpus $corpus)"
cd "$out"
"$bin" "${fuzz_flags[@]}" -max_total_time="$seconds" -print_final_stats=1 "$corpus" 2>&1 | tail -15
