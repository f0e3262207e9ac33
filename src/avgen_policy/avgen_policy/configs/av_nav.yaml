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
    # one core, the waypoint agents' recipe: DAgger on the shortest-path actions for every update with
    # beta held at 0.5 (2 replayed rollouts: here the update, not the simulation, costs), generated
    # training sounds, snapshots to ship from; reasons: docs/presets.md
    env: {num_scenes: 59, map_crop: 200, map_pool: 1, max_geodesic: 0.0, wrong_stop_distance_scale: 0.25}
    model: {hidden: 128, map_size: 200}
    ppo: {num_envs: 8, num_steps: 64, updates: 300, minibatches: 4, lr: 7.0e-4, clip: 0.2, entropy_coef: 0.02,
          lr_floor: 0.2}
    imitation: {updates: 300, beta_start: 1.0, beta_end: 0.5, beta_updates: 100, replay: 2}
    augment: {generated: 0.5}
    train: {val_every: 50, val_episodes: 50, checkpoint_every: 25, keep_every: 25, max_minutes: 60, nproc: 1}
