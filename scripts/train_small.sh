#!/usr/bin/env bash
# Trains the shipped small model (semtrack/models/small.ckpt) on the CPU; see semtrack/models/MODEL.md.
# Data: semtrack dataset make --homes 250 --views 50 --seed 0 -o /tmp/renders10k --workers 2
set -euo pipefail
DATA=${DATA:-/tmp/renders10k}
OUT=${OUT:-/tmp/train_small/run}
mkdir -p "$(dirname "$OUT")"
exec .venv/bin/semtrack -v train --data "$DATA" --model small -o "$OUT" --epochs 12 --seed 0 \
  --set train.ray_class_weights='[1.0,1.5,1.5]' --set train.workers=1 --no-progress "$@"
