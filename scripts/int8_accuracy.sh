#!/usr/bin/env bash
# The int8 path's accuracy on the field study (docs/benchmarks.md, "int8 accuracy"):
# for each model of `cargo run --release --example field_study -- --out target/field_study`,
# a copy is calibrated on day 1 (`aurasense quantize`), then `aurasense eval` on day 2 at
# the model's own threshold in f32 and in int8, and the differences are printed.
# Usage: scripts/int8_accuracy.sh [STUDY_DIR] [MODEL_NAME ...]
set -euo pipefail
cd "$(dirname "$0")/.."
study=${1:-target/field_study}
shift || true
models=("$@")
[ ${#models[@]} -gt 0 ] || models=(model-four-channel model-four-channel-long)
cargo build --release --locked -p aurasense-cli
bin=target/release/aurasense
out=target/int8_accuracy
mkdir -p "$out"
for m in "${models[@]}"; do
  rm -rf "$out/$m"
  cp -r "$study/$m" "$out/$m"
  rm -f "$out/$m/int8.json"
  "$bin" quantize --model "$out/$m" --data "$study/data-moving" --data "$study/data-static" --days 1 --json
  for p in f32 int8; do
    /usr/bin/time -f "$m $p eval: %e s wall, %U s user" \
      "$bin" eval --data "$study/data-moving" --data "$study/data-static" --model "$out/$m" \
      --days 2 --json --no-progress --precision "$p" > "$out/$m-$p.json"
  done
done
python3 - "$out" "${models[@]}" <<'PY'
import json, sys
out, models = sys.argv[1], sys.argv[2:]
keys = ["tpr_static", "tpr_moving", "tnr", "auc", "window_accuracy", "window_auc"]
print("| model | " + " | ".join(f"{k} f32 / int8 (Δ pt)" for k in keys) + " |")
print("| --- " * (len(keys) + 1) + "|")
for m in models:
    a = json.load(open(f"{out}/{m}-f32.json"))
    b = json.load(open(f"{out}/{m}-int8.json"))
    cells = [f"{100*a[k]:.2f} / {100*b[k]:.2f} ({100*(b[k]-a[k]):+.2f})" for k in keys]
    print(f"| {m} | " + " | ".join(cells) + " |")
PY
