#!/usr/bin/env bash
# `make reproduce-paper [SCALE=cpu|ci|paper] [OUT=DIR]`: the paper's evidence end to end, then one report.
#   scenes + datasets → train completion (tiny) ‖ train stereo (generic → plants) → export → Table I, Table II (plant renders; real photographs) →
#   NBV episodes (even-space sweep, WholeNBV, Pred-NBV r100/1000/10000, SemP-NBV, Stem/Leaf/FlowerNBV, oracle,
#   volumetric, SimNBV; ground-truth depth, then SGBM and learned stereo depth) → `sempnbv report`.
# Every stage resumes where a killed run stopped: datasets keep their finished shards, training resumes from
# last.pt, finished evaluations and episodes are not recomputed. Rerun the same command after a crash.
# MODELS=shipped skips the datasets and the training: the episodes use the shipped models (data/models/) and the
# report takes their committed Table I and Table II (what `make train-default` and `make train-default-stereo`
# wrote). MODELS=train (default) builds and trains everything.
set -euo pipefail
cd "$(dirname "$0")/.."

SCALE=${SCALE:-cpu}
BIN=${BIN:-.venv/bin}
SEMPNBV="$BIN/sempnbv"
ORGANS=whole,pred:r100,pred:r1000,pred:r10000,semp,stem,leaf,flower,oracle,volumetric,sim
case "$SCALE" in
  # CI: every stage in seconds (160 × 90 images, 3-view episodes, one epoch / two steps of training), 2 plants.
  ci) CONFIG=configs/ci.yaml; EVEN=even:38,even:11,even:4; NBV_ONLY=(--species B,IC); STEREO_STEPS=(); FINETUNE_STEPS=() ;;
  # CPU (default): the quick configs (NBV at 1280 × 720; times in the Makefile); the paper's even-space sweep,
  # every step 2 … 38 (3 … 40 images).
  cpu) CONFIG=configs/quick.yaml; EVEN=$(seq -s, -f 'even:%g' 2 38)
       NBV_ONLY=(); STEREO_STEPS=(--steps 600); FINETUNE_STEPS=(--steps 1800) ;;
  # Paper scale (a GPU or a cluster): configs/paper.yaml.
  paper) CONFIG=configs/paper.yaml; EVEN=$(seq -s, -f 'even:%g' 2 38); NBV_ONLY=(); STEREO_STEPS=(); FINETUNE_STEPS=() ;;
  *) echo "reproduce-paper: SCALE=$SCALE: expected cpu, ci or paper" >&2; exit 2 ;;
esac
MODELS=${MODELS:-train}
case "$MODELS" in
  train|shipped) ;;
  *) echo "reproduce-paper: MODELS=$MODELS: expected train or shipped" >&2; exit 2 ;;
esac
R=${OUT:-runs/reproduce-$SCALE}
mkdir -p "$R/models"
log() { printf '\n== reproduce-paper (%s) %s: %s\n' "$SCALE" "$(date +%H:%M:%S)" "$*"; }
resume() { [ -f "$1/last.pt" ] && echo --resume || true; }

if [ "$MODELS" = shipped ]; then
  COMPLETION_CKPT=data/models/completion_tiny.pt
  STEREO_CKPT=data/models/stereo_tiny.pt
  TABLES=(data/models/completion_tiny_eval data/models/stereo_tiny_eval data/models/stereo_tiny_eval_real)
  log "the shipped models and their Table I and Table II (data/models/); no datasets, no training"
else
  COMPLETION_CKPT=$R/models/completion.pt
  STEREO_CKPT=$R/models/stereo.pt
  TABLES=("$R/completion_eval" "$R/stereo_eval" "$R/stereo_eval_real")

  log "datasets (completion pairs, plant stereo pairs, generic stereo pairs) → $R"
  "$SEMPNBV" gen-dataset --config "$CONFIG" --only completion --out "$R/completion_data"
  "$SEMPNBV" gen-dataset --config "$CONFIG" --only stereo --out "$R/stereo_data"
  "$SEMPNBV" gen-dataset --config "$CONFIG" --kind stereo-generic --out "$R/stereo_generic"

  log "training: completion on one core, stereo (generic → plants fine-tuning) on the other"
  "$SEMPNBV" train-completion --config "$CONFIG" --data "$R/completion_data/completion.h5" --out "$R/completion" \
    $(resume "$R/completion") > "$R/train_completion.log" 2>&1 & completion=$!
  stereo_status=0
  {
    "$SEMPNBV" train-stereo --config "$CONFIG" --data "$R/stereo_generic/stereo_generic.h5" "${STEREO_STEPS[@]}" \
      --out "$R/stereo/generic" $(resume "$R/stereo/generic") &&
    "$SEMPNBV" train-stereo --config "$CONFIG" --data "$R/stereo_data/stereo.h5" "${FINETUNE_STEPS[@]}" --lr 2e-4 \
      --init-from "$R/stereo/generic/best.pt" --out "$R/stereo/finetune" $(resume "$R/stereo/finetune")
  } > "$R/train_stereo.log" 2>&1 || stereo_status=$?
  completion_status=0
  wait "$completion" || completion_status=$?
  if [ "$completion_status" -ne 0 ] || [ "$stereo_status" -ne 0 ]; then
    echo "reproduce-paper: training failed (completion exit $completion_status, stereo exit $stereo_status);" \
         "see $R/train_completion.log and $R/train_stereo.log, then rerun to resume" >&2
    exit 1
  fi
  "$SEMPNBV" export-completion "$R/completion/best.pt" "$R/models/completion.pt"
  "$SEMPNBV" export-stereo "$R/stereo/finetune/best.pt" "$R/models/stereo.pt"

  log "Table I (completion) and Table II (stereo)"
  [ -f "$R/completion_eval/table1.json" ] ||
    "$SEMPNBV" eval-completion --config "$CONFIG" --data "$R/completion_data/completion.h5" \
      --ckpt "$COMPLETION_CKPT" --out "$R/completion_eval"
  [ -f "$R/stereo_eval/table2.json" ] ||
    "$SEMPNBV" eval-stereo --config "$CONFIG" --data "$R/stereo_data/stereo.h5" \
      --ckpt "tiny · generic only=$R/stereo/generic/best.pt" --ckpt "tiny · generic → plants=$R/models/stereo.pt" \
      --out "$R/stereo_eval"
  "$SEMPNBV" gen-dataset --kind stereo-real --out "$R/stereo_real"
  [ -f "$R/stereo_eval_real/table2.json" ] ||
    "$SEMPNBV" eval-stereo --config "$CONFIG" --data "$R/stereo_real/stereo_real.h5" \
      --ckpt "tiny · generic only=$R/stereo/generic/best.pt" --ckpt "tiny · generic → plants=$R/models/stereo.pt" \
      --out "$R/stereo_eval_real"
fi

log "NBV episodes with ground-truth depth: $EVEN,$ORGANS"
"$SEMPNBV" run-nbv --config "$CONFIG" --scene test "${NBV_ONLY[@]}" --planner "$EVEN,$ORGANS" \
  --ckpt "$COMPLETION_CKPT" --out "$R/nbv/gt"
log "NBV episodes with SGBM and with learned stereo depth: even:11, whole, semp, sim"
"$SEMPNBV" run-nbv --config "$CONFIG" --scene test "${NBV_ONLY[@]}" --planner even:11,whole,semp,sim \
  --ckpt "$COMPLETION_CKPT" --depth sgbm --out "$R/nbv/sgbm"
"$SEMPNBV" run-nbv --config "$CONFIG" --scene test "${NBV_ONLY[@]}" --planner even:11,whole,semp,sim \
  --ckpt "$COMPLETION_CKPT" --depth net --stereo-ckpt "$STEREO_CKPT" --out "$R/nbv/net"

log "report"
"$SEMPNBV" report "${TABLES[@]}" "$R/nbv/gt" "$R/nbv/sgbm" "$R/nbv/net" --out "$R/report"
for f in report.html report.md; do
  [ -s "$R/report/$f" ] || { echo "reproduce-paper: $R/report/$f was not written" >&2; exit 1; }
done
log "done: $R/report/report.html (Markdown twin: $R/report/report.md)"
