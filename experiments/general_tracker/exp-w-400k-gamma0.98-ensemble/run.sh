#!/usr/bin/env bash
# exp-w: the general recipe at 400k steps per seed with gamma 0.98 (run from the repository
# root): three seeds side by side, the shipped deployment base, the ensemble, the suite
set -euo pipefail
bin=.venv/bin
args=(--task random --trajectory '{"max_yaw_rate":2.5}' --domain-randomization --residual pd
      --residual-scale 0.05 --caps-temporal 0.1 --caps-spatial 0.5 --caps-sigma 0.01
      --reward-weights '{"w_heading":0.5,"w_heading_log":0.125}' --algo ddpg --gamma 0.98
      --steps 400000 --eval-every 50000 --checkpoint-every 100000 --no-progress)
start=$(date +%s)
for s in 0 1 2; do "$bin/omni-train" "${args[@]}" --seed $s --out runs/exp-w-s$s > runs/exp-w-s$s.log 2>&1 & done
wait
for s in 0 1 2; do "$bin/omni-actor" rebase runs/exp-w-s$s/actor.pt runs/exp-w-s$s/member.pt --residual pid --ki 0 --ki-body 20 --integral-zone 0.01 --standstill-after 1 --standstill-gain 0.5; done
"$bin/omni-actor" ensemble runs/exp-w.pt runs/exp-w-s{0,1,2}/member.pt
echo "wall $(( $(date +%s) - start )) s"
MKL_CBWR=COMPATIBLE "$bin/omni-eval" --suite --robust --policy runs/exp-w.pt --out experiments/general_tracker/exp-w-400k-gamma0.98-ensemble > /dev/null
