#!/usr/bin/env bash
# One lent-GPU call for the on-policy family (issue 15) and the CPU-profile runs (issue 19):
# a list of `mjx-reach train` runs on the GPU one after another while a second list trains with
# `--platform cpu` on the machine's CPU cores, two cores per run (the 2-core budget of `make train`;
# CPU_CORES=1 gives each run one core). The GPU runs keep cores 0-3; with no GPU_RUNS or BENCH the
# CPU runs take every core.
#
#   run(command="GPU_RUNS=bench/lists/onpolicy_gpu.txt CPU_RUNS=bench/lists/onpolicy_cpu.txt bash bench/onpolicy_session.sh",
#       carry=[".whl"])
#
# Each line of a runs file is: <name> <mjx-reach train arguments>. Every run's summary.json,
# config.yaml, curve.csv, policy.npz and log come back in one tarball (no checkpoints); RUN_S (540)
# bounds the whole call; runs still going then get Ctrl-C (their last checkpoint and exported
# policies stay); NO_POLICIES=1 sends no policy files back. BENCH="<bench/ppo.py flags>" runs
# bench/ppo.py on the GPU first.
set -uo pipefail
cd "$(dirname "$0")/.."
# LOCAL=1: a dry run here, with the venv on PATH instead of the device setup
[ -n "${LOCAL:-}" ] || source bench/device_setup.sh || exit 1
OUT="${OUT:-runs/session_out}"
ROOT=runs/session
mkdir -p "$OUT" "$ROOT/logs"
RUN_S="${RUN_S:-540}"
T0=$(date +%s)
echo "cores $(nproc)  start $(date -u +%H:%M:%S)"

train() {  # name, mjx-reach train arguments...
  local name=$1
  shift
  local left=$((RUN_S - ($(date +%s) - T0)))
  if [ "$left" -le 20 ]; then echo "skip $name (time)"; return; fi
  timeout --signal=INT "$left" python -m train.cli train --run "$name" --runs-dir "$ROOT" \
    --quiet --overwrite "$@" >"$ROOT/logs/$name.log" 2>&1
  echo "$(date -u +%H:%M:%S) $name rc=$? $(tail -1 "$ROOT/logs/$name.log" | cut -c1-200)"
}

CPU_CORES="${CPU_CORES:-2}"
CPU_FIRST=4
[ -n "${GPU_RUNS:-}${BENCH:-}" ] || CPU_FIRST=0

cpu_worker() {  # slot index, lines...
  local slot=$1
  shift
  local first=$((CPU_FIRST + CPU_CORES * slot))
  local line
  for line in "$@"; do
    CUDA_VISIBLE_DEVICES="" JAX_PLATFORMS=cpu taskset -c "$first-$((first + CPU_CORES - 1))" \
      bash -c "$(declare -f train); T0=$T0 RUN_S=$RUN_S ROOT=$ROOT train $line --platform cpu"
  done
}

if [ -n "${CPU_RUNS:-}" ]; then
  mapfile -t lines < <(grep -v '^\s*#' "$CPU_RUNS" | grep -v '^\s*$')
  slots=$((($(nproc) - CPU_FIRST) / CPU_CORES))
  for ((s = 0; s < slots; s++)); do
    mine=()
    for ((i = s; i < ${#lines[@]}; i += slots)); do mine+=("${lines[i]}"); done
    [ ${#mine[@]} -gt 0 ] && cpu_worker "$s" "${mine[@]}" >"$OUT/cpu_$s.txt" 2>&1 &
  done
fi
if [ -n "${BENCH:-}" ]; then  # bench/ppo.py first, for at most BENCH_S seconds
  # shellcheck disable=SC2086
  timeout --signal=INT "${BENCH_S:-240}" taskset -c 0-3 python bench/ppo.py ${BENCH} \
    --out "$OUT/ppo.json" >"$OUT/ppo.log" 2>&1
  echo "$(date -u +%H:%M:%S) bench/ppo.py rc=$?"
fi
if [ -n "${GPU_RUNS:-}" ]; then
  while read -r line; do
    case "$line" in '' | '#'*) continue ;; esac
    taskset -c 0-3 bash -c "$(declare -f train); T0=$T0 RUN_S=$RUN_S ROOT=$ROOT train $line"
  done <"$GPU_RUNS" | tee "$OUT/gpu.txt"
fi
wait
cat "$OUT"/cpu_*.txt 2>/dev/null
# NO_POLICIES=1 leaves the policy files out (10-seed runs of 256x256 nets pass 16 MiB a file)
tar -czf "$OUT/runs.tar.gz" --exclude=checkpoints --exclude='events.out.*' \
  ${NO_POLICIES:+--exclude='*.npz'} -C runs session
echo "end $(date -u +%H:%M:%S)"
