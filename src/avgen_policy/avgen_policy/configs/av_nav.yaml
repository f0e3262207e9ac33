description: >
  AV-NAV (Chen et al. 2020): depth CNN + audio CNN + GRU, the four low-level actions directly.
agent: av_nav
base:
  env: {distance_reward_scale: 1.0, success_reward: 10.0, slack_reward: -0.01, max_steps: 500}
  ppo: {clip: 0.1, lr: 2.5e-4, epochs: 4, minibatches: 1, value_coef: 0.5, entropy_coef: 0.20,
        max_grad_norm: 0.5, gamma: 0.99, gae_lambda: 0.95, adam_eps: 1.0e-5}
presets:
  paper:
    env: {num_scenes: 59, map_crop: 200, map_pool: 1}
    model: {hidden: 512, map_size: 200}
    ppo: {num_envs: 10, num_steps: 150, updates: 40000}
    train: {val_every: 200, val_episodes: 500, checkpoint_every: 100}
  cpu:
    # The 2-core development machine: at most 45 minutes. A wrong STOP costs 0.25 per metre left, as in av_wan's
    # cpu preset (av_wan.yaml). It does not save AV-NAV's STOP: at 1.0 per metre `stop_diagnostics --checkpoint
    # <that model> --decisions 500` gave a STOP probability of 4e-5; at 0.25 (seed 0, 500 updates, 44.3 min,
    # 2026-12-15) train.csv's stop_prob was below 5e-4 from update 32 and about 1e-4 over the last 50 updates,
    # with one training success (around update 111) and SR 0 in every validation. 0.25 is kept for one reward
    # across the agents; neither value lets AV-NAV learn to stop in this budget.
    # 4 minibatches, lr 7e-4 and clip 0.2 (both decayed): with the paper's 1 minibatch, lr 2.5e-4 and clip
    # 0.1 the policy moved by an approx_kl of about 1e-4 per update and never clipped a sample in 255
    # updates; with these the approx_kl is 0.001-0.007 and 1-12 % of the samples are clipped (updates 1-8).
    # Entropy coefficient 0.02 (AV-WaN's) instead of the thesis' 0.2: with 0.2 the action entropy stayed at
    # ln 3 = 1.10 (uniform over forward, left, right) for all 300 updates of a run; with 0.02 it fell from
    # 1.12 to 0.68 within 40 updates.
    # One run takes both cores (train.nproc 2: DD-PPO, 2 x 8 envs, 1024 actions per update). With one process
    # and 300 updates (153,600 actions, 19 min) the training reward stopped rising after about 100 updates
    # with no success; 500 updates of 2 processes give it 3.3 times the actions within the 45 minutes (measured:
    # 42 minutes at 1.0 per metre, the reward flat from update 201 at about -4.5; 44.3 minutes at 0.25, flat
    # from update 101 between -4.9 and -3.0; no success to speak of in either).
    env: {num_scenes: 59, map_crop: 200, map_pool: 1, max_geodesic: 12.0, wrong_stop_distance_scale: 0.25}
    model: {hidden: 128, map_size: 200}
    ppo: {num_envs: 8, num_steps: 64, updates: 500, minibatches: 4, lr: 7.0e-4, clip: 0.2, entropy_coef: 0.02}
    train: {val_every: 50, val_episodes: 50, checkpoint_every: 25, max_minutes: 45, nproc: 2}
