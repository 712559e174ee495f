#!/usr/bin/env bash
# Retrain and re-evaluate the shipped policies from scratch, with their fixed seeds.
#   bash ros_ws/src/omni_ddpg_agent/policies/reproduce.sh [--eval-only] [NAME...]
#   (from the repository root, after `make demo` or `make test` created .venv; default:
#   every policy below)
# For each NAME it runs the omni-train command below into runs/policies/NAME, copies the
# best evaluated actor to NAME.pt and its ONNX file to NAME.onnx, and writes NAME.train.json
# (the command, the settings and the training summary: steps and wall time to each RMSE
# threshold) and NAME.eval.json
# (omni-eval --robust --json: nominal and perturbed plants). --eval-only re-evaluates the
# shipped NAME.pt without training.
# The *_voltage policies command the model's inputs u (--drive voltage: the simulator's
# voltage drive, no wheel-speed loop in between) and stop on their RMSE criterion
# (windowed over 3 evaluations) or their time limit. With the default preset,
# *_voltage_paper_obs take the paper's 13-value observation, *_voltage_paper_reward its
# rewards (R2 for the circle, R1 for the point) and *_voltage_paper_obs_reward both;
# *_voltage_paper_full add the paper preset: the paper's whole setting.
#   bash ros_ws/src/omni_ddpg_agent/policies/reproduce.sh --suite
# rebuilds only the evaluation-suite records suite/<controller>/ (omni-eval --suite --robust:
# suite.md, suite.json, suite.png) of the PID and computed-torque controllers, the shipped
# circle actor, the general tracker and its base controller alone (--base-only), and the
# table of them in docs/suite.md; a run with no NAME
# rebuilds them too, after the policies. general_ddpg (trained on random references, three
# seeds of 1M steps side by side, about 15 minutes on 2 cores) is recorded on the paper's
# circle in its eval.json.
# The evaluation runs under MKL_CBWR=COMPATIBLE (MKL's kernels for every x86-64 CPU), so
# NAME.eval.json holds the same figures on any CPU and the shipped-policy test can check
# them anywhere; training keeps MKL's native kernels (a retrain on another CPU kind gives
# another actor, as one with another seed would).
set -euo pipefail
here=ros_ws/src/omni_ddpg_agent/policies  # run from the repository root
bin=${VENV:-.venv}/bin
declare -A CMD=(
  [circle_ddpg]='--task circle --algo ddpg --seed 0 --steps 250000 --batch-size 256'
  [circle_ddpg_batch128]='--task circle --algo ddpg --seed 0 --steps 250000'
  [point_ddpg]='--task point --algo ddpg --seed 0 --steps 150000'
  [circle_td3]='--task circle --algo td3 --seed 0 --steps 250000'
  [point_td3]='--task point --algo td3 --seed 0 --steps 150000'
  [circle_ddpg_paper]='--task circle --algo ddpg --preset paper --seed 0 --steps 200000 --max-minutes 8'
  [point_ddpg_paper]='--task point --algo ddpg --preset paper --seed 0 --steps 150000 --max-minutes 8'
  [circle_ddpg_voltage]='--task circle --drive voltage --algo ddpg --seed 0 --steps 2000000 --batch-size 256 --stop-threshold 0.015 --max-minutes 15'
  [point_ddpg_voltage]='--task point --drive voltage --algo ddpg --seed 0 --steps 1000000 --stop-threshold 0.005 --max-minutes 10'
  [circle_ddpg_voltage_paper]='--task circle --drive voltage --algo ddpg --preset paper --seed 0 --steps 200000 --max-minutes 8'
  [point_ddpg_voltage_paper]='--task point --drive voltage --algo ddpg --preset paper --seed 0 --steps 150000 --max-minutes 8'
  [circle_ddpg_voltage_paper_obs]='--task circle --drive voltage --observation paper --algo ddpg --seed 0 --steps 400000 --max-minutes 8'
  [point_ddpg_voltage_paper_obs]='--task point --drive voltage --observation paper --algo ddpg --seed 0 --steps 300000 --max-minutes 8'
  [circle_ddpg_voltage_paper_reward]='--task circle --drive voltage --reward r2 --algo ddpg --seed 0 --steps 400000 --max-minutes 8'
  [point_ddpg_voltage_paper_reward]='--task point --drive voltage --reward r1 --algo ddpg --seed 0 --steps 300000 --max-minutes 8'
  [circle_ddpg_voltage_paper_obs_reward]='--task circle --drive voltage --observation paper --reward r2 --algo ddpg --seed 0 --steps 400000 --max-minutes 8'
  [point_ddpg_voltage_paper_obs_reward]='--task point --drive voltage --observation paper --reward r1 --algo ddpg --seed 0 --steps 300000 --max-minutes 8'
  [circle_ddpg_voltage_paper_full]='--task circle --drive voltage --observation paper --reward r2 --algo ddpg --preset paper --seed 0 --steps 200000 --max-minutes 8'
  [point_ddpg_voltage_paper_full]='--task point --drive voltage --observation paper --reward r1 --algo ddpg --preset paper --seed 0 --steps 150000 --max-minutes 8'
  [general_ddpg]='--task random --trajectory {"max_yaw_rate":2.5} --domain-randomization --residual pd --residual-scale 0.05 --caps-temporal 0.1 --caps-spatial 0.5 --caps-sigma 0.01 --reward-weights {"w_heading":0.5,"w_heading_log":0.125} --algo ddpg --steps 1000000 --eval-every 50000 --checkpoint-every 100000'
  [realistic_ddpg]='--task random --trajectory {"max_yaw_rate":2.5} --plant-family both --residual pid --residual-base-file ros_ws/src/omni_ddpg_agent/policies/baselines/pid.json --residual-scale 0.05 --caps-temporal 0.1 --caps-spatial 0.5 --caps-sigma 0.01 --reward-weights {"w_heading":0.5,"w_heading_log":0.125} --algo ddpg --envs 8 --steps 150000 --eval-every 50000 --checkpoint-every 50000 --max-minutes 14'
)
# The deployment step of a policy trained on one residual base and shipped on another
# (omni-actor rebase, the actor itself unchanged): general_ddpg is trained on the
# 'pd' base and shipped with the robot-frame integral added to it (ki_body 20 1/s^2 within
# 1 cm; trained with that integral in the loop, the actor was worse: exp-p in
# experiments/general_tracker), and
# the standstill mode (1 s after the reference stops: half the gains, no integral, no
# actor; docs/general_tracker.md, "The standstill mode").
declare -A DEPLOY=(
  [general_ddpg]='--residual pid --ki 0 --ki-body 20 --integral-zone 0.01 --standstill-after 1 --standstill-gain 0.5'
)
# An ensemble policy (omni-actor ensemble): the command above runs once per seed, the
# runs side by side (runs/policies/NAME-sSEED), and the shipped actor is the mean of the
# seeds' best actors, each on the deployment base: general_ddpg averages seeds 0, 1 and 2
# (one seed's actor leaves an error of its own that the others' partly cancel:
# docs/general_tracker.md). realistic_ddpg is the residual over the tuned PID
# (policies/baselines/pid.json) trained on 8 training draws of the realistic plant, both
# bases (--plant-family both), the three seeds side by side (150k steps, at most 14 minutes)
# (docs/learning_vs_baselines.md); it is evaluated on the protocol (omni-eval --protocol).
# general_ddpg's recipe and deployment, cut to 200k steps per seed (below)
CMD[general_ddpg_fast]=${CMD[general_ddpg]/--steps 1000000 --eval-every 50000/--steps 200000 --eval-every 25000}
DEPLOY[general_ddpg_fast]=${DEPLOY[general_ddpg]}
# the recipe in minutes: general_ddpg's with gamma 0.98 and 3-step returns, 150k steps per
# seed, validated at 75k and 150k (docs/general_tracker.md, "The recipe in minutes")
CMD[general_ddpg_nstep]=${CMD[general_ddpg]/--steps 1000000 --eval-every 50000/--gamma 0.98 --n-step 3 --steps 150000 --eval-every 75000}
DEPLOY[general_ddpg_nstep]=${DEPLOY[general_ddpg]}
declare -A SEEDS=(
  [general_ddpg]='0 1 2'
  [general_ddpg_fast]='0 1 2'
  [general_ddpg_nstep]='0 1 2'
  [realistic_ddpg]='0 1 2'
)
eval_only=0 suite=0
if [ "${1:-}" = --eval-only ]; then eval_only=1; shift; fi
if [ "${1:-}" = --suite ]; then suite=1; shift; fi
names=("$@")
if [ ${#names[@]} -eq 0 ] && [ $suite = 0 ]; then
  suite=1
  names=(circle_ddpg circle_ddpg_batch128 point_ddpg circle_td3 point_td3 circle_ddpg_paper
         point_ddpg_paper circle_ddpg_voltage point_ddpg_voltage circle_ddpg_voltage_paper
         point_ddpg_voltage_paper circle_ddpg_voltage_paper_obs point_ddpg_voltage_paper_obs
         circle_ddpg_voltage_paper_reward point_ddpg_voltage_paper_reward
         circle_ddpg_voltage_paper_obs_reward point_ddpg_voltage_paper_obs_reward
         circle_ddpg_voltage_paper_full point_ddpg_voltage_paper_full general_ddpg general_ddpg_fast
         general_ddpg_nstep realistic_ddpg)
fi
# general_ddpg_fast is the general tracker's recipe cut to 200k steps per seed, an attempt
# at the recipe in minutes (docs/general_tracker.md, "The recipe in minutes"): it took
# 346 s on 2 cores and its suite median is worse than its base's alone. It is judged on the
# suite as soon as it is trained; so is general_ddpg_nstep, the recipe in minutes.
SUITE_AFTER=' general_ddpg_fast general_ddpg_nstep '
# the actors the nodes and the docs' headline use are installed (policies/); the others are
# ablations, kept in the repository (policies/ablations/)
INSTALLED=' circle_ddpg point_ddpg general_ddpg '
for name in "${names[@]+"${names[@]}"}"; do
  args=${CMD[$name]:?unknown policy $name}
  dest=$here
  [[ $INSTALLED == *" $name "* ]] || dest=$here/ablations
  task=$(sed -E 's/.*--task ([a-z]+).*/\1/' <<< "$args")
  if [ "$task" = random ]; then task=circle; fi  # a general tracker's record: the paper's circle
  seeds=${SEEDS[$name]:-}
  if [ $eval_only = 0 ] && [ -n "$seeds" ]; then
    deploy=${DEPLOY[$name]:-}
    members=() pids=()
    start=$(date +%s.%N)  # the recipe's wall time: the runs, the rebases, the ensemble
    mkdir -p runs/policies  # the runs' logs go beside them
    for seed in $seeds; do
      out=runs/policies/$name-s$seed
      rm -rf "$out"
      echo "== $name, seed $seed: omni-train $args --seed $seed (log: $out.log)"
      # shellcheck disable=SC2086
      "$bin/omni-train" $args --seed "$seed" --out "$out" --no-progress > "$out.log" 2>&1 &
      pids+=($!)
      members+=("$out/member.pt")
    done
    for _ in "${pids[@]}"; do
      if ! wait -n; then  # the first run to fail stops the others; nothing is shipped
        kill "${pids[@]}" 2> /dev/null || true
        echo "reproduce.sh: a training run of $name failed; see runs/policies/$name-s*.log" >&2
        exit 1
      fi
    done
    pids=()
    for seed in $seeds; do  # the rebases side by side
      out=runs/policies/$name-s$seed
      if [ -n "$deploy" ]; then
        # shellcheck disable=SC2086
        "$bin/omni-actor" rebase "$out/actor.pt" "$out/member.pt" $deploy &
        pids+=($!)
      else
        cp "$out/actor.pt" "$out/member.pt"
      fi
    done
    for pid in "${pids[@]+"${pids[@]}"}"; do wait "$pid"; done
    "$bin/omni-actor" ensemble "$dest/$name.pt" "${members[@]}"
    "$bin/omni-export" "$dest/$name.pt" --onnx "$dest/$name.onnx"
    wall=$("$bin/python" -c "import sys; print(round(float(sys.argv[2]) - float(sys.argv[1]), 1))" \
      "$start" "$(date +%s.%N)")
    echo "   $name: trained, rebased and folded in $wall s"
    "$bin/python" - "$name" "$args" "$dest" "$deploy" "$wall" $seeds <<'PY'
import json, os, sys
name, args, here, deploy, wall, *seeds = sys.argv[1:]
runs = [f'runs/policies/{name}-s{seed}' for seed in seeds]
members = [{'seed': int(seed), 'out': run,
            'settings': json.load(open(f'{run}/settings.json')),
            'summary': json.load(open(f'{run}/summary.json'))} for seed, run in zip(seeds, runs)]
record = {'command': f'omni-train {args} --seed SEED', 'seeds': [int(s) for s in seeds],
          # the recipe (seed {seeds[0]}'s; the members differ in seed and out only)
          'settings': members[0]['settings'], 'members': members,
          'ensemble': f"omni-actor ensemble {here}/{name}.pt "
                      + ' '.join(f'{run}/member.pt' for run in runs),
          # wall time of the seeds' runs side by side, their rebases, the ensemble and its
          # ONNX export (not the evaluation after it)
          'wall_time_s': float(wall), 'cpus': os.cpu_count()}
if deploy:  # the base each member runs on, set after training
    record['deploy'] = f'omni-actor rebase RUN/actor.pt RUN/member.pt {deploy}'
json.dump(record, open(f'{here}/{name}.train.json', 'w'), indent=2)
PY
  elif [ $eval_only = 0 ]; then
    out=runs/policies/$name
    rm -rf "$out"
    echo "== $name: omni-train $args"
    # shellcheck disable=SC2086
    "$bin/omni-train" $args --out "$out" --no-progress
    deploy=${DEPLOY[$name]:-}
    if [ -n "$deploy" ]; then
      # shellcheck disable=SC2086
      "$bin/omni-actor" rebase "$out/actor.pt" "$dest/$name.pt" $deploy
      "$bin/omni-export" "$dest/$name.pt" --onnx "$dest/$name.onnx"
    else
      cp "$out/actor.pt" "$dest/$name.pt"
      cp "$out/actor.onnx" "$dest/$name.onnx"
    fi
    "$bin/python" - "$name" "$args" "$out" "$dest" "$deploy" <<'PY'
import json, sys
name, args, out, here, deploy = sys.argv[1:]
summary = json.load(open(f'{out}/summary.json'))
settings = json.load(open(f'{out}/settings.json'))
record = {'command': f'omni-train {args}', 'settings': settings, 'summary': summary}
if deploy:  # the base the shipped actor runs on, set after training
    record['deploy'] = f'omni-actor rebase {out}/actor.pt {here}/{name}.pt {deploy}'
json.dump(record, open(f'{here}/{name}.train.json', 'w'), indent=2)
PY
  fi
  MKL_CBWR=COMPATIBLE "$bin/omni-eval" --policy "$dest/$name.pt" --task "$task" --robust \
    --record "$dest/$name.eval.json" --png "$dest/$name.png" > /dev/null
  echo "   $(grep -m1 -o '"rmse_m": [0-9.e-]*' "$dest/$name.eval.json")"
  if [[ $SUITE_AFTER == *" $name "* ]]; then  # a recipe judged on the suite
    echo "== suite: $name"
    MKL_CBWR=COMPATIBLE "$bin/omni-eval" --suite --policy "$dest/$name.pt" --robust \
      --out "$here/suite/$name" > /dev/null
  fi
done
if [ $suite = 1 ]; then
  for policy in pid computed-torque "$here/circle_ddpg.pt" "$here/general_ddpg.pt"; do
    name=$(basename "$policy" .pt)
    echo "== suite: $name"
    MKL_CBWR=COMPATIBLE "$bin/omni-eval" --suite --policy "$policy" --robust \
      --out "$here/suite/$name" > /dev/null
  done
  echo "== suite: general_ddpg-base (the general tracker's base controller alone)"
  MKL_CBWR=COMPATIBLE "$bin/omni-eval" --suite --policy "$here/general_ddpg.pt" --base-only \
    --robust --out "$here/suite/general_ddpg-base" > /dev/null
  "$bin/omni-report" suite-table --write docs/suite.md "PID=$here/suite/pid/suite.json" \
    "computed torque=$here/suite/computed-torque/suite.json" \
    "DDPG circle actor=$here/suite/circle_ddpg/suite.json" \
    "general tracker=$here/suite/general_ddpg/suite.json" \
    "its base alone=$here/suite/general_ddpg-base/suite.json" > /dev/null
  echo "   docs/suite.md: the suite table rebuilt"
fi
