#!/bin/bash
# Side-by-side training speed: the C++ Trainer (deepfake_bench) vs the identical model and
# loop in Python PyTorch (bench_train.py, Debian python3-torch), same thread count,
# alternating runs so machine-load drift hits all alike. Prints the rates and the ratios.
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

# Columns: cpp = the product's trainer (caching tensor allocator, common/util/torch_cpu_cache.h);
# cpp_nocache = the same with libtorch's default allocator (--torch_cpu_cache=0); python = the
# reference as Debian ships it; python_tuned = the reference with glibc told never to mmap or
# trim (MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=4 GiB), the closest a Python user gets
# without writing an allocator.
tuned=(env MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=4294967296)
field() { echo "$1" | tr ' ' '\n' | awk -F= -v k="$2" '$1 == k {print $2}'; }
med() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END{print a[int((NR+1)/2)]}'; }
ratio() { awk -v c="$1" -v p="$2" 'BEGIN{printf "%.3f", c/p}'; }

for res in "${resolutions[@]}"; do
  steps="${STEPS:-5}"
  [ "$res" -ge 128 ] && steps="${STEPS128:-2}"
  common=(--resolution="$res" --batch=16 --steps="$steps" --repeats=1 --threads="$threads"
          --warmup_steps=1)
  cpp=() cppn=() py=() pyt=() cppc=() pyc=()
  for ((r = 0; r < rounds; r++)); do
    cl=$("$bench" --mode=train "${common[@]}" | grep '^cpp ')
    nl=$("$bench" --mode=train "${common[@]}" --torch_cpu_cache=0 | grep '^cpp ')
    pl=$(/usr/bin/python3 "$here/bench_train.py" "${common[@]}")
    tl=$("${tuned[@]}" /usr/bin/python3 "$here/bench_train.py" "${common[@]}")
    cpp+=("$(field "$cl" median)"); cppn+=("$(field "$nl" median)")
    py+=("$(field "$pl" median)"); pyt+=("$(field "$tl" median)")
    cppc+=("$(field "$cl" it/cpu_s)"); pyc+=("$(field "$pl" it/cpu_s)")
    echo "res=$res round=$r cpp_it/s=${cpp[-1]} cpp_nocache_it/s=${cppn[-1]}" \
         "python_it/s=${py[-1]} python_tuned_it/s=${pyt[-1]}" \
         "cpp_it/cpu_s=${cppc[-1]} python_it/cpu_s=${pyc[-1]}"
  done
  mc=$(med "${cpp[@]}") mn=$(med "${cppn[@]}") mp=$(med "${py[@]}") mt=$(med "${pyt[@]}")
  ratios=()
  for ((r = 0; r < rounds; r++)); do ratios+=("$(ratio "${cpp[$r]}" "${py[$r]}")"); done
  echo "SUMMARY res=$res batch=16 threads=$threads cpp_median=$mc python_median=$mp" \
       "ratio_of_medians=$(ratio "$mc" "$mp")" \
       "per_round_ratio_median=$(med "${ratios[@]}")"
  echo "SUMMARY_BASELINES res=$res cpp_nocache_median=$mn python_tuned_median=$mt" \
       "cpp/cpp_nocache=$(ratio "$mc" "$mn") cpp/python_tuned=$(ratio "$mc" "$mt")"
  mcc=$(med "${cppc[@]}"); mpc=$(med "${pyc[@]}")
  echo "SUMMARY_CPU res=$res cpp_it/cpu_s=$mcc python_it/cpu_s=$mpc ratio=$(ratio "$mcc" "$mpc")"
done
