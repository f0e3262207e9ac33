description: >
  AV-WaN (Chen et al. 2021): audio CNN + geometric-map CNN + acoustic-map CNN + GRU, 81 waypoints
  masked by navigability, a shortest-path planner for the low-level actions. No AFSO, no
  augmentation.
agent: av_wan
base:
  env: {distance_reward_scale: 0.25, success_reward: 10.0, slack_reward: -0.01, max_steps: 500}
  ppo: {clip: 0.1, lr: 2.5e-4, epochs: 4, minibatches: 1, value_coef: 0.5, entropy_coef: 0.02,
        max_grad_norm: 0.5, gamma: 0.99, gae_lambda: 0.95, adam_eps: 1.0e-5}
presets:
  paper:  # thesis 4.4 / ss_baselines: 5 envs x 150 steps, 10,000 updates (7.5 M decisions)
    env: {num_scenes: 59, map_crop: 200, map_pool: 1}
    model: {hidden: 512, map_size: 200}
    ppo: {num_envs: 5, num_steps: 150, updates: 10000}
    train: {val_every: 100, val_episodes: 500, checkpoint_every: 50}
  cpu:
    # one core per run, the same recipe as av_gen (DAgger with beta held at 0.5 for every update, no
    # PPO phase; generated training sounds; snapshots to ship from); reasons: docs/presets.md
    env: {num_scenes: 59, map_crop: 192, map_pool: 3, max_geodesic: 0.0, distance_reward_scale: 1.0,
          wrong_stop_distance_scale: 0.25}
    model: {hidden: 128, map_size: 64}
    ppo: {num_envs: 8, num_steps: 32, updates: 300, lr: 7.0e-4, clip: 0.2, minibatches: 4, gae_lambda: 0.5,
          lr_floor: 0.2}
    imitation: {updates: 300, beta_start: 1.0, beta_end: 0.5, beta_updates: 100, replay: 4}
    augment: {generated: 0.5}  # half the sources are generated sounds of no family
    train: {val_every: 50, val_episodes: 50, checkpoint_every: 25, keep_every: 25, max_minutes: 90, nproc: 1}
