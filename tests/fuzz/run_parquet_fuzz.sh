#!/usr/bin/env bash
# Builds the Parquet reader fuzzer with clang (libFuzzer + ASan + UBSan) and runs it.
#
# usage: tests/fuzz/run_parquet_fuzz.sh [SECONDS] [BUILD_DIR]
#   SECONDS    how long to fuzz (default 60)
#   BUILD_DIR  where to build (default build/fuzz)
# Exit 0: no crash found; 1: a crash (the reproducer is in BUILD_DIR/crash-*); 77: clang or
# libFuzzer is not installed (CTest reports the test as skipped).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
seconds=${1:-60}
out=${2:-$root/build/fuzz}
cxx=$(command -v clang++-14 || command -v clang++ || true)
if [ -z "$cxx" ]; then
  echo "clang++ not found: install clang-14 and libclang-rt-14-dev (scripts/bootstrap does)"; exit 77
fi
mkdir -p "$out/corpus"
bin="$out/parquet_reader_fuzz"
sources=(
  "$root/tests/fuzz/parquet_reader_fuzz.cc"
  "$root"/src/fluxvla/io/parquet/{compression,encoding,metadata,reader,schema,thrift_compact}.cc
  "$root"/src/fluxvla/core/{array,check,dtype,text}.cc
)
newest=$(ls -t "${sources[@]}" | head -1)
if [ ! -x "$bin" ] || [ "$newest" -nt "$bin" ]; then
  echo "building $bin"
  if ! "$cxx" -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
      -I"$root/src" "${sources[@]}" -lsnappy -lzstd -lz -lfmt -o "$bin" 2>"$out/build.log"; then
    if grep -q "fuzzer" "$out/build.log"; then
      echo "libFuzzer runtime missing (libclang-rt-14-dev):"; tail -3 "$out/build.log"; exit 77
    fi
    cat "$out/build.log"; exit 1
  fi
fi
cp -n "$root"/tests/fuzz/corpus/parquet/* "$out/corpus/" 2>/dev/null || true
echo "fuzzing the Parquet reader for ${seconds}s (corpus $out/corpus)"
cd "$out"
ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1 "$bin" -max_total_time="$seconds" -rss_limit_mb=2048 \
  -max_len=65536 -timeout=10 -print_final_stats=1 corpus 2>&1 | tail -15
