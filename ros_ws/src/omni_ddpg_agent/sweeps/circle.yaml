# A sweep of omni-train runs on the circle (omni-sweep; see omni_ddpg_agent/sweep.py):
# 2 batch sizes x 3 seeds x 2 draws of the learning rates = 12 trials of 60,000 steps,
# early stopping by ASHA from the second evaluation on.
name: circle-lr
settings:
  task: circle
  eval_every: 10000
space:
  actor_lr: {loguniform: [1.0e-4, 3.0e-3]}
  critic_lr: {loguniform: [1.0e-4, 3.0e-3]}
  batch_size: {grid: [64, 128]}
seeds: [0, 1, 2]
samples: 2
metric: rmse
budget: {steps: 60000, minutes: 5}
asha: {grace_period: 2, reduction_factor: 2}
