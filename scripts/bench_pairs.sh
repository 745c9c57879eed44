#!/usr/bin/env bash
# The #12 speed targets of docs/benchmarks.md as paired runs: for each target (the
# paper network at batch 1, f32 and int8, 1 and 2 threads, each int8 kernel given), N
# pairs of one engine run and one onnxruntime run back to back (the order alternating
# from pair to pair), so that both sides of a pair meet the same load of a shared
# machine. Prints a Markdown table: each side's median and range, every pair's ratio
# (engine / onnxruntime) and the median of the pair ratios.
#
# usage: scripts/bench_pairs.sh [PAIRS] [INT8_KERNEL ...]   (default: 5 pairs; the int8
#        kernels `amx` and `avx512-vnni` where this CPU has them; run from the
#        repository root after `cargo build --release -p aurasense-cli`)
set -euo pipefail
BIN=${BIN:-target/release/aurasense}
ORT=${ORT:-../shared/tools/ort-reference/run}
SECONDS_PER=${SECONDS_PER:-1}
PAIRS=${1:-5}
shift || true
if [ "$#" -gt 0 ]; then
    KERNELS=("$@")
else
    KERNELS=()
    for k in amx avx512-vnni; do
        if "$BIN" bench --preset paper --precision int8 --kernel "$k" --seconds 0.01 --json >/dev/null 2>&1; then
            KERNELS+=("$k")
        fi
    done
fi
engine_ms() { "$BIN" bench --preset paper --batch 1 --seconds "$SECONDS_PER" --json "$@" |
    sed -n 's/.*"ms_per_window":\([0-9.eE+-]*\).*/\1/p'; }
ort_ms() { "$ORT" --in-channels 2 --batches 1 --seconds "$SECONDS_PER" "$@" |
    sed -n 's/^threads.*: \([0-9.]*\) ms\/window.*/\1/p'; }
# median of the arguments
median() { printf '%s\n' "$@" | sort -g | awk '{v[NR]=$1} END{print (NR%2 ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2)}'; }
range() { printf '%s\n' "$@" | sort -g | awk 'NR==1{lo=$1} {hi=$1} END{printf "%.3f-%.3f", lo, hi}'; }
echo "pairs from $(date -u +%H:%M) UTC, load average $(cut -d' ' -f1-3 /proc/loadavg), $PAIRS pairs of ${SECONDS_PER} s runs"
echo
echo "| precision | kernel | threads | engine ms: median (range) | onnxruntime ms: median (range) | pair ratios | median ratio |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
row() { # precision kernel threads -- engine args
    local p=$1 k=$2 t=$3
    shift 3
    local e=() o=() r=()
    for i in $(seq "$PAIRS"); do
        local em om
        if [ $((i % 2)) -eq 1 ]; then
            em=$(engine_ms "$@" --threads "$t")
            om=$(ort_ms --threads "$t" --precision "$p")
        else
            om=$(ort_ms --threads "$t" --precision "$p")
            em=$(engine_ms "$@" --threads "$t")
        fi
        e+=("$em")
        o+=("$om")
        r+=("$(echo "$em / $om" | bc -l)")
    done
    local ratios
    ratios=$(printf '%.2f ' "${r[@]}")
    printf '| %s | %s | %s | %.3f (%s) | %.3f (%s) | %s | **%.2f** |\n' "$p" "$k" "$t" \
        "$(median "${e[@]}")" "$(range "${e[@]}")" "$(median "${o[@]}")" "$(range "${o[@]}")" \
        "${ratios% }" "$(median "${r[@]}")"
}
for t in 1 2; do
    row f32 "$("$BIN" bench --preset paper --seconds 0.01 --json | sed -n 's/.*"kernel":"\([^"]*\)".*/\1/p')" "$t"
    for k in "${KERNELS[@]}"; do
        row int8 "$k" "$t" --precision int8 --kernel "$k"
    done
done
