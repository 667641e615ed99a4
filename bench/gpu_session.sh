#!/usr/bin/env bash
# One lent-GPU call (bench/README.md): the study (resumable, time-limited) and, with BENCH=1, the
# PPO and off-policy benchmarks; what it made comes back in a few files under $OUT.
#
#   run(command="STUDY_S=420 bash bench/gpu_session.sh", carry=[".whl", "runs/study"])
#   run(command="MJX_REACH_COMMIT=<sha> RESULTS=docs/results SB3_ARGS=\"--algos a2c\" STUDY_S=420 \
#       bash bench/gpu_session.sh", carry=[".whl"])
#
# Environment: STUDY_S (seconds after which the study starts no new phase, default 300),
# STUDY_ARGS (more `mjx-reach study` flags, e.g. "--algos ppo sac_her" or "--jobs 3"; the
# families default to `--families study`, the study's own cells, unless STUDY_ARGS names
# others), RESULTS (the
# study's --out, default runs/study/results; docs/results adds to the committed cells, and the
# changed files come back in results.tar.gz), SB3_ARGS (if set, a second `mjx-reach study
# --families sb3` process with these flags runs beside the first on the machine's CPU cores,
# JAX on the CPU, so the GPU stays the study cells'), BENCH=1 (also bench/ppo.py and the
# td3/ddpg throughput of bench/offpolicy.py), BENCH_S (seconds for each).
# A carried runs/study (what an earlier call sent back, unpacked) is resumed cell by cell.
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/device_setup.sh || exit 1
OUT="${OUT:-runs/gpu_out}"
mkdir -p "$OUT" runs/study runs/bench
STUDY_S="${STUDY_S:-300}"
BENCH_S="${BENCH_S:-120}"
RESULTS="${RESULTS:-runs/study/results}"
nproc
date -u +"start %H:%M:%S"
touch runs/.round_start

if [ -n "${SB3_ARGS:-}" ]; then
  # shellcheck disable=SC2086  # SB3_ARGS is a list of flags
  JAX_PLATFORMS=cpu timeout --signal=INT $((STUDY_S + 90)) python -m train.cli study \
    --families sb3 --time-limit "$STUDY_S" --work runs/study/work --out "$RESULTS" $SB3_ARGS \
    >"$OUT/sb3.log" 2>&1 &
  sb3_pid=$!
fi

# shellcheck disable=SC2086  # STUDY_ARGS is a list of flags
case " ${STUDY_ARGS:-} " in *" --families "*) ;; *) STUDY_ARGS="--families study ${STUDY_ARGS:-}" ;; esac
timeout --signal=INT $((STUDY_S + 90)) python -m train.cli study --time-limit "$STUDY_S" \
  --work runs/study/work --out "$RESULTS" ${STUDY_ARGS:-} 2>&1 | tee "$OUT/study.log"
date -u +"study done %H:%M:%S"
if [ -n "${sb3_pid:-}" ]; then
  wait "$sb3_pid"
  date -u +"sb3 done %H:%M:%S"
  tail -n 30 "$OUT/sb3.log"
fi

if [ "${BENCH:-0}" = 1 ]; then
  timeout --signal=INT "$BENCH_S" python bench/ppo.py --limit 30 --out "$OUT/ppo.json" 2>&1 |
    tee "$OUT/ppo.log" | grep -v "^\s*$" | tail -20
  timeout --signal=INT "$BENCH_S" python bench/offpolicy.py --algos td3 ddpg --skip-brax \
    --chunks 3 --time-limit 30 --out runs/bench/offpolicy 2>&1 | tail -20
  cp runs/bench/offpolicy/results.json "$OUT/offpolicy.json" 2>/dev/null
fi

# Finished cells without their checkpoints (the off-policy replay buffers are hundreds of MiB).
tar -czf "$OUT/study.tar.gz" --exclude=checkpoints --exclude='events.out.*' -C runs study
if [ "$RESULTS" != runs/study/results ]; then
  find "$RESULTS" -type f -newer runs/.round_start -print0 | tar -czf "$OUT/results.tar.gz" --null -T -
fi
ls -la "$OUT"
date -u +"end %H:%M:%S"
