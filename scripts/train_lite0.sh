#!/usr/bin/env bash
# Trains the EfficientNet-Lite0 ray networks (spread + boundary heads) on views rendered on the fly
# in the photo style (never the held-out style), from the wheel's ImageNet weights. The run folder
# is resumable: rerun with RESUME=1 to continue from its last.ckpt (on another machine too).
#   CPU (2 cores, beside other work):   scripts/train_lite0.sh
#   GPU (one prepared run, <= 10 min):  WORKERS=14 BATCH=64 STEPS=1500 EPOCHS=6 LIMIT=540 scripts/train_lite0.sh
# Env: RUN (folder), INIT (start from a checkpoint's weights: a new run), SEED, HOMES, STEPS (per
# epoch), EPOCHS, WORKERS (render processes), THREADS (torch threads; 1 beside other work: on 2 busy
# cores a step took 5 s with 1 thread and 25 s with 2), BATCH, LIMIT (seconds; the run stops there
# and keeps its last finished epoch's checkpoint).
set -euo pipefail
RUN=${RUN:-training/lite0}
ARGS=(--data render --config photo --homes "${HOMES:-4000}" --views 8 --data-seed 0 --backbone efficientnet_lite0
      --set net.depth_spread=true --set net.boundary_head=true --set train.freeze_encoder_levels=1
      --set train.lr=0.0005 --set "train.workers=${WORKERS:-1}" --set "train.threads=${THREADS:-1}" --set "train.batch_size=${BATCH:-32}"
      --set 'train.ray_class_weights=[1.0,1.5,1.5]' --set "train.max_steps_per_epoch=${STEPS:-350}"
      --set train.max_val_views=480 --epochs "${EPOCHS:-3}" --seed "${SEED:-0}" -o "$RUN" --no-progress)
[ -n "${RESUME:-}" ] && ARGS+=(--resume)
[ -n "${INIT:-}" ] && ARGS+=(--init "$INIT")
exec timeout "${LIMIT:-0}" .venv/bin/semtrack -v train "${ARGS[@]}"
