#!/usr/bin/env bash
# How results/ numbers from the GPU machine are produced (see ../shared/gpu/README.md for the stack).
# Runs on the GPU machine from the repo root, after `bash .gpu-b/install.sh`:
#   bash tools/gpu/session.sh first  <commit> <train_seconds>   # benches + a new DELTA 26x16 run
#   bash tools/gpu/session.sh bench  <commit> 0                 # benches only
#   bash tools/gpu/session.sh train  <commit> <train_seconds> [off|physics|step] [hydra overrides...]
#   bash tools/gpu/session.sh resume <commit> <train_seconds> [overrides: env.cuda_graph=, train.compile=]
#   bash tools/gpu/session.sh profile <commit> 0                # where DELTA's training step spends time
#   bash tools/gpu/session.sh probe  <commit> <s>  # physics trace, encoder bench, env graphs at 4096, njmax, profile in <s>
#   bash tools/gpu/session.sh benchtrain <commit> <s>  # env + encoder bench, then resume with the rest of <s>
#   bash tools/gpu/session.sh measure <commit> <s>  # train-step iteration, rollout profile, env on a policy, env scaling
#   bash tools/gpu/session.sh together <commit> <s> "<run> <mode> [args...]" "<run> <mode> [args...]" ...
#     two or more runs at once on one GPU (a training iteration leaves the device idle part of the time:
#     host launches and syncs, the eager update; several processes may keep it busier than one, which is not
#     measured yet), each one `RUN_NAME=<run> session.sh <mode>
#     <commit> <s> [args...]` (mode train or resume) under PYTORCH_ALLOC_CONF=${TOGETHER_ALLOC:-
#     expandable_segments:True} (reserved memory close to what is allocated: an 80 GB card holds a DELTA
#     and an AME run at 4096 envs, ~31 + ~38 GB; an MLP run as a third needs the H200's memory); each run's
#     records, latest checkpoint and log come back as one file, $OUT/<run>.tar (the device returns at most
#     8 files), for tools/gpu/ingest.sh <that tar> ...
#   bash tools/gpu/session.sh timing <commit> <s per arm> [hydra overrides...]  # Table III's timing runs:
#     short runs of each TIMING_ARMS entry (default "ame:std delta:std ame:high delta:high"), one after
#     another in this call, TIMING_ITERS iterations each (default 12), seed TIMING_SEED (0), TIMING_ENVS
#     envs (4096), env.cuda_graph TIMING_GRAPH (physics), DELTA arms on encoder.sampler TIMING_DELTA_SAMPLER
#     (fused), AME arms on encoder.attention TIMING_AME_ATTENTION (reference), under runs/gpu-timing/; copied
#     to $OUT/timing/<name>/ with each arm's log as $OUT/timing/<name>.log (docs/tables.md "Timing runs")
#     (BENCH_MODES="physics step": env modes to bench; BENCH_ENCODERS=0: skip the encoder bench;
#      PROFILE_ENCODER=1: profile DELTA's training step first and resume compiled if that is >= 1.3x faster)
# Everything worth keeping is copied under $OUT (bench/ and run/).
# The tree must fit beside a stack half in 64 MiB: bash tools/gpu/room.sh check (here, before the calls).
# Before the session, here: python tools/gpu/aot_cache.py --cache /tmp/aot &&
#   tar --exclude='*.cu' -C /tmp/aot -cJf .warp-aot/aot.tar.xz .   (~4 min on 2 cores, ~8 MB), and carry
# .warp-aot with .gpu-b: it saves the ~55 s of kernel compilation a fresh GPU machine spends otherwise.
set -uo pipefail
mode=$1 commit=$2 train_s=$3
export PYTHONPATH=$PWD/src:/tmp/gpu-site WARP_CACHE_PATH=$PWD/.warp-cache DELTALOCO_COMMIT=$commit
export PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
mkdir -p "$out/bench" "$out/run"
# kernels pre-compiled for sm_90 on the CPU machine (tools/gpu/aot_cache.py), if they came along
if [[ -f .warp-aot/aot.tar.xz && ! -f .warp-cache/.aot-unpacked ]]; then
  mkdir -p .warp-cache && tar -xJf .warp-aot/aot.tar.xz -C .warp-cache && touch .warp-cache/.aot-unpacked
fi
# RUN_NAME=<name>: another run under runs/gpu (default: the first DELTA run)
run=runs/gpu/${RUN_NAME:-delta-26x16-standard-s0}
# forward+backward throughput of every encoder at the four map sizes of issue #2 (150 s at most)
encoder_bench() {
  timeout 150 python -m deltaloco.bench encoders --device cuda --warmup 3 --iters 10 \
    --maps 26x16 41x25 81x49 161x97 --out "$out/bench" 2>&1 | grep -v "^Module" | tail -30
}
# the fastest env.cuda_graph mode that worked at 4096 envs in $out/bench/env.json (physics, the default, if
# none was measured)
best_graph() {
  python - "$out/bench/env.json" <<'PY'
import json, sys
try:
    rows = [r for r in json.load(open(sys.argv[1])) if r["num_envs"] == 4096 and r.get("env_steps_per_s")]
except OSError:
    rows = []
print(max(rows, key=lambda r: r["env_steps_per_s"])["cuda_graph"] if rows else "physics")
PY
}
if [[ $mode == first || $mode == bench ]]; then
  nvidia-smi -L
  timeout 240 python -m deltaloco.bench env --device cuda --num-envs 4096 1024 8192 --map 41x25 --steps 50 \
    --warmup 10 --cuda-graph off physics step --out "$out/bench" 2>&1 | grep -v "^Module" | tail -20
  encoder_bench
  graph=$(best_graph)
  [[ $mode == bench ]] && { ls -la "$out"/*; exit 0; }
fi
if [[ $mode == first || $mode == train ]]; then
  [[ $mode == train ]] && graph=${4:-off}
  echo "training with env.cuda_graph=$graph"
  python -m deltaloco.train encoder=delta map=std env.cuda_graph="$graph" train.runs_dir=runs/gpu \
    train.run_name="$(basename "$run")" train.max_wall_s="$train_s" train.print_every=5 "${@:5}" 2>&1 \
    | grep -v "^Module"
elif [[ $mode == profile || $mode == probe ]]; then
  # probe: the third argument is the seconds this script may take (install.sh comes before it);
  # a step runs only if its timeout still fits, in this order of importance.
  budget=$train_s; (( budget <= 0 )) && budget=520
  fits() { (( SECONDS + $1 <= budget )); }
  nvidia-smi -L
  if [[ $mode == probe ]]; then
    # where the physics substep goes (MuJoCo Warp's event trace) and how full njmax/nconmax are
    fits 90 && timeout 90 python tools/gpu/profile_physics.py --num-envs 4096 --out "$out/bench" 2>&1 \
      | grep -v "^Module" | tee "$out/bench/physics_profile.txt"
    fits 150 && encoder_bench
    fits 140 && timeout 140 python -m deltaloco.bench env --device cuda --num-envs 4096 --map 41x25 --steps 50 \
      --warmup 10 --cuda-graph off step --out "$out/bench" 2>&1 | grep -v "^Module" | tail -6
    fits 80 && timeout 80 python -m deltaloco.bench env --device cuda --num-envs 4096 --map 41x25 --steps 50 \
      --warmup 10 --cuda-graph off --out "$out/bench_njmax" env.solver.njmax=256 2>&1 | grep -v "^Module" | tail -4
  fi
  left=$((budget - SECONDS))
  (( left >= 40 )) && timeout $left python tools/gpu/profile_encoder.py --compile 2>&1 | grep -v "^Module" \
    | tee "$out/bench/profile.txt"
  ls -la "$out"/*
  exit 0
elif [[ $mode == timing ]]; then
  nvidia-smi -L
  envs=${TIMING_ENVS:-4096} seed=${TIMING_SEED:-0}
  mkdir -p "$out/timing"
  for arm in ${TIMING_ARMS:-ame:std delta:std ame:high delta:high}; do
    enc=${arm%%:*} map=${arm##*:}
    name=timing-$enc-$map-${envs}env-s$seed
    echo "== $name"
    extra=()  # DELTA variants on their fused sampler (TIMING_DELTA_SAMPLER=reference for the other),
    # AME on TIMING_AME_ATTENTION (reference; folded keeps no keys or values, about half the memory of
    # backward: meant for AME 41x25 at 4096 envs, not yet run on a GPU)
    [[ $enc == delta* ]] && extra=(encoder.sampler="${TIMING_DELTA_SAMPLER:-fused}")
    [[ $enc == ame ]] && extra=(encoder.attention="${TIMING_AME_ATTENTION:-reference}")
    python -m deltaloco.train encoder="$enc" map="$map" env.num_envs="$envs" \
      env.cuda_graph="${TIMING_GRAPH:-physics}" "${extra[@]}" \
      seed="$seed" train.runs_dir=runs/gpu-timing train.run_name="$name" \
      train.max_iterations="${TIMING_ITERS:-12}" train.max_wall_s="$train_s" train.eval_interval=100000 \
      train.runner.save_interval=100000 train.print_every=1 "${@:4}" 2>&1 | grep -v "^Module" \
      > "$out/timing/$name.log"
    tail -4 "$out/timing/$name.log"
    # a run that failed before its first iteration leaves no folder (deltaloco.train removes it): its log
    # (kept beside the runs, outside any run folder) says why
    [[ -d runs/gpu-timing/$name ]] || { echo "$name: no run folder; see $out/timing/$name.log"; continue; }
    mkdir -p "$out/timing/$name"
    for f in metrics.csv status.json config.yaml; do cp "runs/gpu-timing/$name/$f" "$out/timing/$name/"; done
  done
  ls -la "$out"/timing/*
  exit 0
elif [[ $mode == resume ]]; then
  python -m deltaloco.train resume=$run train.max_wall_s="$train_s" "${@:4}" 2>&1 | grep -v "^Module"
elif [[ $mode == measure ]]; then
  # the measurements the open speed issues ask for, in <s> seconds, most needed first: the training
  # iteration (DELTA fused and compiled, AME folded and compiled), a training rollout step's profile,
  # the env on a trained policy's actions (MEASURE_POLICY, a run under runs/gpu; skipped if not carried),
  # then the env scaling table (MEASURE_MAPS, default both maps; 1024-16384 envs, physics / step /
  # physics-only)
  nvidia-smi -L
  budget=$train_s; (( budget <= 0 )) && budget=560
  left() { echo $((budget - SECONDS)); }
  delta_fused=encoder.sampler=fused
  delta_best=encoder.sampler=fused,train.matmul_precision=high,train.compile=reduce-overhead,env.cuda_graph=step
  ame_folded=encoder.attention=folded
  ame_best=encoder.attention=folded,train.matmul_precision=high,train.compile=reduce-overhead,env.cuda_graph=step
  # MEASURE_TRAIN_STEP=0 / MEASURE_PROFILE=0: skip the iteration part / the rollout profile
  [[ ${MEASURE_TRAIN_STEP:-1} == 1 ]] && (( $(left) > 120 )) && timeout $(( $(left) < 300 ? $(left) : 300 )) \
    python -m deltaloco.bench train-step \
    --device cuda --maps 26x16 --encoders delta ame --parts update iteration --update-encoders delta ame \
    --update-maps 26x16 --iterations 2 --warmup-iterations 1 --update-repeats 1 --max-s 260 --out "$out/ts" \
    --variants "fused:$delta_fused,env.cuda_graph=physics@delta" "best:$delta_best@delta" \
    "folded:$ame_folded,env.cuda_graph=physics@ame" "afbest:$ame_best@ame" 2>&1 | grep -v "^Module" | tail -14
  [[ ${MEASURE_PROFILE:-1} == 1 ]] && (( $(left) > 90 )) && timeout 90 python tools/gpu/profile_rollout.py \
    --num-envs 4096 encoder=delta \
    encoder.sampler=fused env.cuda_graph=step 2>&1 | grep -v "^Module" | tee "$out/bench/rollout_profile.txt" \
    | tail -24
  # the env on a trained policy's actions (training's contact load; runs/gpu/$MEASURE_POLICY carried)
  policy=runs/gpu/${MEASURE_POLICY:-delta-26x16-standard-4096env-s0}
  [[ -d $policy/checkpoints ]] && (( $(left) > 100 )) && timeout $(( $(left) < 200 ? $(left) : 200 )) \
    python -m deltaloco.bench env --device cuda --num-envs 4096 8192 --cuda-graph step --policy "$policy" \
    --settle 200 --steps 30 --warmup 5 --out "$out/bench" 2>&1 | grep -v "^Module" | tail -4
  # and on random actions of the training's initial exploration (N(0, 3^2)), settled the same way
  (( $(left) > 100 )) && timeout $(( $(left) < 150 ? $(left) : 150 )) python -m deltaloco.bench env \
    --device cuda --num-envs 4096 8192 --cuda-graph step --action-std 3 --settle 200 --steps 30 --warmup 5 \
    --out "$out/bench" 2>&1 | grep -v "^Module" | tail -4
  for map in ${MEASURE_MAPS:-41x25 26x16}; do
    (( $(left) > 100 )) && timeout $(( $(left) - 10 )) python -m deltaloco.bench env --device cuda \
      --num-envs 4096 8192 1024 16384 --map $map --cuda-graph physics step --physics-only --steps 30 \
      --warmup 5 --out "$out/bench" 2>&1 | grep -v "^Module" | tail -12
  done
  ls -la "$out"/*
  exit 0
elif [[ $mode == together ]]; then
  nvidia-smi -L
  specs=("${@:4}")
  (( ${#specs[@]} >= 2 )) || { echo "together needs two or more run specs, got ${#specs[@]}" >&2; exit 2; }
  pids=()
  for spec in "${specs[@]}"; do
    read -r -a words <<< "$spec"
    name=${words[0]} sub=${words[1]:-}
    [[ $sub == train || $sub == resume ]] || { echo "together: mode of '$name' must be train or resume" >&2; exit 2; }
    mkdir -p "/tmp/together-$name"
    # the kernel cache was unpacked above; each start is staggered so the builds do not all peak at once
    # both names: the older one is the one some torch releases read (pytorch/pytorch#183387)
    alloc=${TOGETHER_ALLOC:-expandable_segments:True}
    PYTORCH_ALLOC_CONF=$alloc PYTORCH_CUDA_ALLOC_CONF=$alloc OUT=/tmp/together-$name RUN_NAME=$name \
      bash "$0" "$sub" "$commit" "$train_s" "${words[@]:2}" > "/tmp/together-$name/train.log" 2>&1 &
    pids+=($!)
    sleep 20
  done
  wait "${pids[@]}"
  for spec in "${specs[@]}"; do
    name=${spec%% *}
    echo "== $name"; grep -E "^it |budget reached|Error|error:" "/tmp/together-$name/train.log" | tail -4
    mkdir -p "/tmp/together-$name/run" && cp "/tmp/together-$name/train.log" "/tmp/together-$name/run/"
    tar -C "/tmp/together-$name" -cf "$out/$name.tar" run
  done
  rmdir "$out/bench" "$out/run" 2>/dev/null
  ls -la "$out"
  exit 0
elif [[ $mode == benchtrain ]]; then
  # the env at 4096 envs in its three execution modes (each in its own process), the encoder benchmark at
  # all four maps, then the run resumed with the fastest mode and what is left of <s> seconds (90 s kept
  # for building the env, the first iteration and the last checkpoint; no resume under 120 s)
  nvidia-smi -L
  # BENCH_MODES="physics step" BENCH_ENCODERS=0 when those numbers are already in results/
  # BENCH_MODES=none: no env bench (then the run resumes with env.cuda_graph=physics)
  [[ ${BENCH_MODES:-} != none ]] && timeout 210 python -m deltaloco.bench env --device cuda --num-envs 4096 \
    --map 41x25 --steps 50 --warmup 10 --cuda-graph ${BENCH_MODES:-off physics step} --out "$out/bench" 2>&1 \
    | grep -v "^Module" | tail -8
  [[ ${BENCH_ENCODERS:-1} == 1 ]] && encoder_bench
  graph=$(best_graph)
  # PROFILE_ENCODER=1: time DELTA's mini-batch step eager / TF32 / bf16 / torch.compile first, and resume
  # with train.compile=default if the compiled step was at least 1.3x faster (compile changes no numbers)
  compile=()
  if [[ ${PROFILE_ENCODER:-0} == 1 ]]; then
    timeout 150 python tools/gpu/profile_encoder.py --compile 2>&1 | grep -v "^Module" | tee "$out/bench/profile.txt"
    ratio=$(grep -oP 'torch.compile: .*, \K[0-9.]+(?=x eager)' "$out/bench/profile.txt")
    [[ -n $ratio ]] && awk "BEGIN{exit !($ratio >= 1.3)}" && compile=(train.compile=default)
  fi
  left=$((train_s - SECONDS - 90))
  if (( left >= 120 )); then
    echo "resuming with env.cuda_graph=$graph ${compile[*]} train.max_wall_s=$left"
    python -m deltaloco.train resume=$run env.cuda_graph="$graph" "${compile[@]}" train.max_wall_s="$left" \
      "${@:4}" 2>&1 | grep -v "^Module"
  else
    echo "no time left to resume ($left s); fastest env.cuda_graph: $graph"
  fi
else
  echo "unknown mode '$mode'; valid: first bench train resume benchtrain timing profile probe measure together" >&2
  exit 2
fi
for f in metrics.csv status.json config.yaml; do cp "$run/$f" "$out/run/" 2>/dev/null; done
ls -t "$run"/checkpoints/*.pt 2>/dev/null | head -1 | xargs -r -I{} cp {} "$out/run/"
ls -la "$out"/*
