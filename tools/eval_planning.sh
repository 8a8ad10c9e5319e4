#!/usr/bin/env bash
# `make eval-planning [SCALE=cpu|ci] [OUT=DIR]`: the planning evaluation, from runs to the committed results page.
#   1. the 12 test plants of the built-in test scene × 3 seeds, GT depth, the shipped completion model, at the
#      camera's 1280 × 720 mode (configs/quick.yaml): even-space with 3, 5, 8 and 12 images, volumetric,
#      SimNBV (organ-aware and whole-plant, with the model and with the true surface), the grid oracle and the
#      rich oracle (its episodes cost minutes of rendering each), 12 views each; then, on the first seed only,
#      SimNBV without completion (WholeNBV and SemP-NBV are compared with these in `make demo` and in
#      `make reproduce-paper`);
#   2. the 4 plants of kinds the library does not contain (`plants foreign`), isolated, × 3 seeds: even-8,
#      volumetric and SimNBV;
#   3. `sempnbv compare` of each → $RESULTS/test/ and $RESULTS/foreign/ (report.md + PNG).
# Every run resumes: rerun after a crash. SCALE=ci: 2 plants, 1 seed, configs/ci.yaml (seconds; CI runs it).
set -euo pipefail
cd "$(dirname "$0")/.."

SCALE=${SCALE:-cpu}
BIN=${BIN:-.venv/bin}
SEMPNBV="$BIN/sempnbv"
PLANNERS=even:38,even:16,even:11,even:7,volumetric,sim,sim:whole,sim/truth,oracle,oracle:rich
FIRST_SEED_PLANNERS=sim/none
FOREIGN_PLANNERS=even:11,volumetric,sim
case "$SCALE" in
  ci) CONFIG=configs/ci.yaml; SEEDS=1; ONLY=(--species B,IC); VIEWS=4 ;;
  cpu) CONFIG=configs/quick.yaml; SEEDS=3; ONLY=(); VIEWS=12 ;;
  *) echo "eval-planning: SCALE=$SCALE: expected cpu or ci" >&2; exit 2 ;;
esac
R=${OUT:-runs/eval-planning-$SCALE}
RESULTS=${RESULTS:-$R/results}
log() { printf '\n== eval-planning (%s) %s: %s\n' "$SCALE" "$(date +%H:%M:%S)" "$*"; }

log "test plants × $SEEDS seeds → $R/test"
"$SEMPNBV" run-nbv --config "$CONFIG" --scene test "${ONLY[@]}" --seeds "$SEEDS" --views "$VIEWS" \
  --planner "$PLANNERS" --out "$R/test"
log "test plants, first seed: SimNBV without completion → $R/test"
"$SEMPNBV" run-nbv --config "$CONFIG" --scene test "${ONLY[@]}" --seeds 1 --views "$VIEWS" \
  --planner "$FIRST_SEED_PLANNERS" --out "$R/test"

log "plants of kinds the library does not contain → $R/foreign"
"$SEMPNBV" plants foreign --config "$CONFIG" --out "$R/foreign_plants"
FOREIGN=()
for ply in "$R"/foreign_plants/*.ply; do FOREIGN+=(--plants "$ply"); done
"$SEMPNBV" run-nbv --config "$CONFIG" "${FOREIGN[@]}" --seeds "$SEEDS" --views "$VIEWS" \
  --planner "$FOREIGN_PLANNERS" --out "$R/foreign"

log "comparisons → $RESULTS"
rm -rf "$RESULTS/test" "$RESULTS/foreign"   # only what this script writes (gain_audit/ is make gain-audit's)
"$SEMPNBV" compare "$R/test" --out "$RESULTS/test"
"$SEMPNBV" compare "$R/foreign" --out "$RESULTS/foreign"
log "done: $RESULTS/test/report.md, $RESULTS/foreign/report.md"
