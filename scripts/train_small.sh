#!/usr/bin/env bash
# Trains the shipped small model (semtrack/models/small.ckpt) on the CPU in the two runs of
# semtrack/models/MODEL.md: from scratch (seed 0, 16 epochs; the shipped run 1 was stopped and
# resumed with other schedule lengths, see MODEL.md's history), then fine-tuned from it for 24
# epochs with a fresh schedule (seed 1). The shipped file is RUN2/model.ckpt.
# Data: semtrack dataset make --homes 250 --views 50 --seed 0 -o /tmp/renders10k --workers 2
# Only the second run:  INIT=semtrack/models/small.ckpt scripts/train_small.sh
set -euo pipefail
DATA=${DATA:-/tmp/renders10k}
RUN1=${RUN1:-/tmp/train_small/run}
RUN2=${RUN2:-/tmp/train_small/ft}
COMMON=(--data "$DATA" --backbone small --set train.ray_class_weights='[1.0,1.5,1.5]' --set train.workers=1 --no-progress)
mkdir -p "$(dirname "$RUN1")" "$(dirname "$RUN2")"
if [ -z "${INIT:-}" ]; then
  .venv/bin/semtrack -v train "${COMMON[@]}" -o "$RUN1" --epochs 16 --seed 0
  INIT="$RUN1/model.ckpt"
fi
.venv/bin/semtrack -v train "${COMMON[@]}" -o "$RUN2" --epochs 24 --seed 1 --init "$INIT"
