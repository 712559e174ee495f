#!/usr/bin/env bash
# exp-v, exp-w, exp-x and exp-x2 (exp-x rerun on another host): the general recipe with
# gamma 0.98 and fewer steps per seed (run from the repository root): three seeds side by
# side, the shipped deployment base, the ensemble and its suite record in
# experiments/general_tracker/NAME-ensemble.
#   bash experiments/general_tracker/short_recipe.sh exp-v-200k-gamma0.98 200000 25000
#   bash experiments/general_tracker/short_recipe.sh exp-w-400k-gamma0.98 400000 50000
#   bash experiments/general_tracker/short_recipe.sh exp-x-300k-gamma0.98 300000 50000
#   bash experiments/general_tracker/short_recipe.sh exp-x2-300k-gamma0.98 300000 50000  (exp-x again)
# Flags after the three arguments go to omni-train after the recipe's own (exp-y: fewer,
# larger updates on the same samples per step, the learning rates scaled by sqrt 2):
#   bash experiments/general_tracker/short_recipe.sh exp-y-300k-batch256 300000 50000 \
#     --batch-size 256 --updates-per-step 0.125 --actor-lr 1.41e-3 --critic-lr 1.41e-3
# SEEDS (default "0 1 2") names the seeds trained side by side (exp-z: two seeds):
#   SEEDS="0 1" bash experiments/general_tracker/short_recipe.sh exp-z-300k-2seeds 300000 100000
set -euo pipefail
name=$1 steps=$2 every=$3 run=runs/${1%-*-*}  # exp-v-200k-gamma0.98: runs/exp-v
read -r -a seeds <<< "${SEEDS:-0 1 2}"
members=()
for s in "${seeds[@]}"; do members+=("$run-s$s/member.pt"); done
bin=.venv/bin
args=(--task random --trajectory '{"max_yaw_rate":2.5}' --domain-randomization --residual pd
      --residual-scale 0.05 --caps-temporal 0.1 --caps-spatial 0.5 --caps-sigma 0.01
      --reward-weights '{"w_heading":0.5,"w_heading_log":0.125}' --algo ddpg --gamma 0.98
      --steps "$steps" --eval-every "$every" --checkpoint-every 100000 --no-progress "${@:4}")
mkdir -p runs
start=$(date +%s)
for s in "${seeds[@]}"; do "$bin/omni-train" "${args[@]}" --seed $s --out "$run-s$s" > "$run-s$s.log" 2>&1 & done
wait
for s in "${seeds[@]}"; do
  "$bin/omni-actor" rebase "$run-s$s/actor.pt" "$run-s$s/member.pt" --residual pid --ki 0 \
    --ki-body 20 --integral-zone 0.01 --standstill-after 1 --standstill-gain 0.5
done
"$bin/omni-actor" ensemble "$run.pt" "${members[@]}"
echo "wall $(( $(date +%s) - start )) s"
MKL_CBWR=COMPATIBLE "$bin/omni-eval" --suite --robust --policy "$run.pt" \
  --out "experiments/general_tracker/$name-ensemble" > /dev/null
