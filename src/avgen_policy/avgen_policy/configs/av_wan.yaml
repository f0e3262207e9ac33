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
    # The 2-core development machine: at most 45 minutes, about 3 % of the paper's 7.5 M decisions. To learn
    # anything in that budget: a small network, a 64 x 64 map (the 19.2 m crop max-pooled by 3), training
    # episodes of at most 12 m, a faster optimiser (lr 7e-4, clip 0.2, both still decayed linearly), and a
    # denser reward: 1.0 per metre of progress and, at a STOP short of the goal, minus 1.0 per metre still to
    # go. With the SoundSpaces reward alone (0.25 per metre, nothing for a wrong STOP) every cpu run we made
    # collapsed within 30 updates to stopping after a few decisions (measured: episodes per update rising
    # from 4 to 60, SR 0). Evaluation uses the fixed benchmark episodes, uncapped, and reports the metrics only.
    # 4 minibatches (2 envs each), 16 gradient steps per update: with 1 minibatch the policy moved by an
    # approx_kl of 0.0005-0.002 per update with no clipped samples, and was still near uniform after 175
    # updates; with 4 the approx_kl is 0.005-0.012 and 8-17 % of the samples are clipped (av_wan, updates
    # 12-36). One run takes both cores (train.nproc 2: DD-PPO, 2 x 8 envs, 512 decisions per update):
    # 400 updates with validation every 100 took 37 (av_wan) and 41 (av_gen) minutes; av_gen's mean training
    # reward was flat from update 251, av_wan's still rose by 6 % of its gain over the last 50 updates
    # (`learning_curves`). With one process each, side by side, the same 400 updates took 31 and 38 minutes and
    # both rewards were still rising at the end. On a slower machine a 450-update run was on course for 47
    # minutes (6.3 s per update after update 150, 40-60 s per validation); after later hot-path work (706b7f2)
    # the 400-update run took 35 minutes there (4.6-5.0 s per update after update 300, 25-40 s per
    # validation), which leaves room for about 100 more updates in 45 minutes (not tried).
    env: {num_scenes: 59, map_crop: 192, map_pool: 3, max_geodesic: 12.0, distance_reward_scale: 1.0,
          wrong_stop_distance_scale: 1.0}
    model: {hidden: 128, map_size: 64}
    ppo: {num_envs: 8, num_steps: 32, updates: 400, lr: 7.0e-4, clip: 0.2, minibatches: 4}
    train: {val_every: 100, val_episodes: 50, checkpoint_every: 25, max_minutes: 45, nproc: 2}
