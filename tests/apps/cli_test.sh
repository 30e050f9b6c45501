#!/usr/bin/env bash
# Behaviour of the `fluxvla` CLI: exit codes, messages that name the offending path, outputs.
# Run by CTest with FLUXVLA_BIN and FLUXVLA_SOURCE_DIR set.
set -u
bin="${FLUXVLA_BIN:?}"
src="${FLUXVLA_SOURCE_DIR:?}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0
passes=0

check() {  # check NAME EXPECTED_RC NEEDLE -- command...
  local name=$1 want_rc=$2 needle=$3
  shift 4
  local out rc
  out=$("$@" 2>&1)
  rc=$?
  if [ "$rc" -ne "$want_rc" ]; then
    echo "FAIL $name: exit $rc, expected $want_rc"; echo "$out" | head -20; failures=$((failures + 1)); return
  fi
  if [ -n "$needle" ] && ! grep -qF -- "$needle" <<<"$out"; then
    echo "FAIL $name: output lacks '$needle'"; echo "$out" | head -20; failures=$((failures + 1)); return
  fi
  echo "ok   $name"
  passes=$((passes + 1))
}

check version 0 "fluxvla 0." -- "$bin" version
check help 0 "config" -- "$bin" --help
check no-subcommand 2 "" -- "$bin"
check unknown-subcommand 2 "" -- "$bin" frobnicate

# Every shipped experiment config resolves.
for cfg in $(find "$src/configs" -name '*.yaml' -not -path '*/_base_/*' | sort); do
  check "resolve ${cfg#$src/}" 0 "" -- "$bin" config resolve "$cfg"
done

mkdir -p "$work/_base_"
cat >"$work/_base_/a.yaml" <<'YAML'
model:
  width: 256
  dims: [1, 2, 3]
YAML
cat >"$work/exp.yaml" <<'YAML'
_base_: [_base_/a.yaml]
head:
  width: ${model.width}
YAML
check resolve-interpolates 0 "width: 512" -- "$bin" config resolve "$work/exp.yaml" --set model.width=512
check resolve-json 0 '"dims": [' -- "$bin" config resolve "$work/exp.yaml" --format json
check resolve-raw 0 'width: "${model.width}"' -- "$bin" config resolve "$work/exp.yaml" --raw
check resolve-bad-index 1 "index [7] is out of range for 'model.dims' (length 3)" -- \
  "$bin" config resolve "$work/exp.yaml" --set 'model.dims[7]=1'
check resolve-missing-file 2 "" -- "$bin" config resolve "$work/nope.yaml"
cat >"$work/bad_ref.yaml" <<'YAML'
a: ${b.c}
YAML
check resolve-missing-ref 1 "reference \${b.c} not found" -- "$bin" config resolve "$work/bad_ref.yaml"

# The resolved YAML is itself a config that resolves to the same thing.
"$bin" config resolve "$work/exp.yaml" >"$work/resolved.yaml"
check resolve-idempotent 0 "" -- bash -c "\"$bin\" config resolve \"$work/resolved.yaml\" | cmp - \"$work/resolved.yaml\""

check registry 0 "PostProcessor" -- "$bin" registry
check registry-json 0 '"categories"' -- "$bin" registry --format json
check registry-unknown-category 1 "did you mean 'Transform'?" -- "$bin" registry Transfrom
check bad-log-level 2 "" -- "$bin" --log-level loud version
# The configuration reference is generated from the registry and must stay in sync.
check registry-doc-fresh 0 "" -- bash -c "\"$bin\" registry --format markdown | diff -u \"$src/docs/registry.md\" -"


echo "$passes passed, $failures failed"
[ "$failures" -eq 0 ]
