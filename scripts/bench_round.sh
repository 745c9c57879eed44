#!/usr/bin/env bash
# One round of the CNN speed comparison of docs/benchmarks.md: the engine's f32 and
# int8 kernels beside onnxruntime's f32 and int8 (QDQ) on the paper network, 1 and 2
# threads, batch 1 and 10, back to back, printed as a Markdown table (ms per window and
# the ratio to onnxruntime of the same precision, threads and batch).
#
# usage: scripts/bench_round.sh [KERNEL ...]    (the int8 kernels; default: every one
#        this CPU has but the portable one; f32 runs on every f32 kernel it has,
#        `avx512f` and `faer`; run from the repository root after
#        `cargo build --release -p aurasense-cli`)
set -euo pipefail
BIN=${BIN:-target/release/aurasense}
ORT=${ORT:-../shared/tools/ort-reference/run}
SECONDS_PER=${SECONDS_PER:-3}
if [ "$#" -gt 0 ]; then
    KERNELS=("$@")
else
    KERNELS=()
    for k in amx avx512-vnni avx2; do
        if "$BIN" bench --preset paper --precision int8 --kernel "$k" --seconds 0.01 --json >/dev/null 2>&1; then
            KERNELS+=("$k")
        fi
    done
fi
F32_KERNELS=()
for k in avx512f faer; do
    if "$BIN" bench --preset paper --kernel "$k" --seconds 0.01 --json >/dev/null 2>&1; then
        F32_KERNELS+=("$k")
    fi
done
ms() { sed -n 's/.*"ms_per_window":\([0-9.eE+-]*\).*/\1/p'; }
declare -A ORT_MS
for p in f32 int8; do
    while read -r _ t _ b ms_ _; do
        ORT_MS[$p,$t,${b%:}]=$ms_
    done < <("$ORT" --in-channels 2 --threads 1 2 --batches 1 10 --precision "$p" --seconds "$SECONDS_PER" | grep '^threads')
done
echo "round $(date -u +%H:%M) UTC, load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| precision | kernel | threads | batch | engine ms | onnxruntime ms | ratio |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for t in 1 2; do
    for b in 1 10; do
        for fk in "${F32_KERNELS[@]}"; do
            e=$("$BIN" bench --preset paper --kernel "$fk" --threads "$t" --batch "$b" --seconds "$SECONDS_PER" --json | ms)
            o=${ORT_MS[f32,$t,$b]}
            printf '| f32 | %s | %s | %s | %.3f | %.3f | %.2f |\n' "$fk" "$t" "$b" "$e" "$o" "$(echo "$e / $o" | bc -l)"
        done
        for k in "${KERNELS[@]}"; do
            e=$("$BIN" bench --preset paper --precision int8 --kernel "$k" --threads "$t" --batch "$b" --seconds "$SECONDS_PER" --json | ms)
            o=${ORT_MS[int8,$t,$b]}
            printf '| int8 | %s | %s | %s | %.3f | %.3f | %.2f |\n' "$k" "$t" "$b" "$e" "$o" "$(echo "$e / $o" | bc -l)"
        done
    done
done
