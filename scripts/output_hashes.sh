#!/usr/bin/env bash
# Hashes what the command line and the examples write, so a refactor can show that
# outputs stay byte-identical: run it before and after, and diff the two lists.
#
#   scripts/output_hashes.sh BIN_DIR OUT_DIR > hashes.txt
#
# BIN_DIR holds the `aurasense` binary and the example binaries (`cusum`, `envelope`,
# `scalogram`) built in release: target/release and target/release/examples.
# Every step is seeded, so two builds of the same behaviour print the same list.
set -euo pipefail
bin="$1"
out="$2"
bin=$(cd "$bin" && pwd)
rm -rf "$out"
mkdir -p "$out"
cd "$out"
out=.
a="$bin/aurasense"
ex="$bin/examples"
"$a" simulate --scenario field-moving-arm --seed 3 --trials 2 --days 2 --negatives 2 --no-progress --out "$out/moving" >/dev/null
"$a" simulate --scenario field-moving-arm-static-object --seed 4 --trials 2 --days 2 --negatives 2 --no-progress --out "$out/static" >/dev/null
"$a" simulate --scenario hand-touch --seed 5 --no-progress --out "$out/hand" >/dev/null
"$a" simulate --scenario arm-noise --seed 6 --duration 2 --no-progress --out "$out/noise" >/dev/null
"$a" analyze --help >/dev/null
rec=$(ls "$out"/moving/*.wav 2>/dev/null | head -1 || true)
[ -n "$rec" ] || rec=$(find "$out/moving" -name '*.wav' | sort | head -1)
"$a" analyze "$rec" --json >"$out/analyze.json" 2>/dev/null || true
"$a" train --data "$out/moving" --data "$out/static" --out "$out/model" --channels 4 --layers 3 --steps 5 --epochs 2 --no-progress >"$out/train.txt" 2>&1
"$a" eval --data "$out/moving" --data "$out/static" --model "$out/model" --json \
  --windows-out "$out/windows.csv" --decisions-out "$out/decisions.csv" >"$out/eval.json"
"$a" eval --data "$out/moving" --model "$out/model" --json --precision int8 >"$out/eval_int8.json"
"$a" score "$rec" --model "$out/model" --out "$out/scores.csv" >/dev/null
"$a" detect "$rec" --model "$out/model" >"$out/detect.jsonl"
"$a" calibrate --help >/dev/null
for e in cusum envelope; do
  if [ -x "$ex/$e" ]; then "$ex/$e" >"$out/example_$e.txt" 2>&1 || echo "example $e failed" >"$out/example_$e.txt"; fi
done
# everything, with the training's wall-clock times taken out of its log and report
find . -type f ! -name train.txt ! -name report.json | sort | xargs sha256sum
sed -E 's/ in [0-9.]+ s;/ in _ s;/' train.txt | sha256sum | sed 's/-$/train.txt (time removed)/'
sed -E 's/"([a-z_]*seconds)": ?[0-9.e+-]+/"\1": _/g' model/report.json | sha256sum | sed 's/-$/model\/report.json (times removed)/'
