#!/bin/bash
# Side-by-side training speed: the C++ Trainer (deepfake_bench) vs the identical model and
# loop in Python PyTorch (bench_train.py, Debian python3-torch), same thread count,
# alternating runs so machine-load drift hits both alike. Prints both rates and the ratio.
#   common/deepfake/bench_compare.sh [BUILD_DIR] [THREADS] [ROUNDS] [RESOLUTIONS...]
# e.g. common/deepfake/bench_compare.sh /work/build-deepfake 2 3 64 128
# Timed steps per run: STEPS (default 5) below 128 px, STEPS128 (default 2) from 128 px.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-build}"
threads="${2:-2}"
rounds="${3:-3}"
resolutions=("${@:4}")
[ ${#resolutions[@]} -eq 0 ] && resolutions=(64 128)
bench="$(find "$build" -name deepfake_bench -type f -perm -u+x | head -1)"
[ -x "$bench" ] || { echo "deepfake_bench not found under $build (ninja deepfake_bench)"; exit 1; }
export OMP_NUM_THREADS="$threads"

for res in "${resolutions[@]}"; do
  steps="${STEPS:-5}"
  [ "$res" -ge 128 ] && steps="${STEPS128:-2}"
  cpp=() py=() cppc=() pyc=()
  for ((r = 0; r < rounds; r++)); do
    cl=$("$bench" --mode=train --resolution="$res" --batch=16 --steps="$steps" --repeats=1 \
        --threads="$threads" --warmup_steps=1 | grep '^cpp ')
    pl=$(/usr/bin/python3 "$here/bench_train.py" --resolution="$res" --batch=16 --steps="$steps" \
        --repeats=1 --threads="$threads" --warmup_steps=1)
    field() { echo "$1" | tr ' ' '\n' | awk -F= -v k="$2" '$1 == k {print $2}'; }
    c=$(field "$cl" median); p=$(field "$pl" median)
    cc=$(field "$cl" it/cpu_s); pc=$(field "$pl" it/cpu_s)
    cpp+=("$c"); py+=("$p"); cppc+=("$cc"); pyc+=("$pc")
    echo "res=$res round=$r cpp_it/s=$c python_it/s=$p cpp_it/cpu_s=$cc python_it/cpu_s=$pc"
  done
  med() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END{print a[int((NR+1)/2)]}'; }
  mc=$(med "${cpp[@]}")
  mp=$(med "${py[@]}")
  ratios=()
  for ((r = 0; r < rounds; r++)); do
    ratios+=("$(awk -v c="${cpp[$r]}" -v p="${py[$r]}" 'BEGIN{printf "%.3f", c/p}')")
  done
  echo "SUMMARY res=$res batch=16 threads=$threads cpp_median=$mc python_median=$mp" \
       "ratio_of_medians=$(awk -v c="$mc" -v p="$mp" 'BEGIN{printf "%.3f", c/p}')" \
       "per_round_ratio_median=$(med "${ratios[@]}")"
  mcc=$(med "${cppc[@]}"); mpc=$(med "${pyc[@]}")
  echo "SUMMARY_CPU res=$res cpp_it/cpu_s=$mcc python_it/cpu_s=$mpc" \
       "ratio=$(awk -v c="$mcc" -v p="$mpc" 'BEGIN{printf "%.3f", c/p}')"
done
