"""PPO controllers trained on the batched gymnasium environments (`ppo.PPOTrainer`).

`config` holds the settings and presets, `policy` the per-body networks stacked over bodies,
`rollout` the rollout tensors and GAE, `losses` PPO's loss terms and per-body gradient
clipping, `storage` the output directory, `run` the whole job (bodies in, directory out).
"""
