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
    # episodes of at most 12 m, a faster optimiser (lr 7e-4, clip 0.2, both still decayed linearly), a denser
    # reward (1.0 per metre of progress and, at a STOP short of the goal, minus 0.25 per metre still to go) and
    # GAE lambda 0.5. Evaluation uses the fixed benchmark episodes, uncapped, and reports the metrics only.
    # Why this reward: with the SoundSpaces reward (0.25 per metre, nothing for a wrong STOP) every cpu run
    # collapsed within 30 updates to stopping after a few decisions (episodes per update rising from 4 to 60,
    # SR 0). With minus 1.0 per metre at a wrong STOP, STOP died instead: train.csv's stop_prob fell from 0.005
    # to 0.001 within 10 updates and to about 2e-4 everywhere, before any success had been seen. Those agents
    # reached the goal node in 50-70 % of their training episodes but never stopped there (SR 0 in training and
    # validation in every run and probe with that reward on the slower machine, seeds 0 and 1). At minus 0.25 per
    # metre STOP sinks at first too (4.5e-4 by update 13-15) but comes back once the agent approaches the sound
    # (0.05-0.2 from update 39, seed 0, and 59, seed 1): seed 0 reached training SR 0.02 by update 34 and 0.17
    # over its last 50 updates. Lambda 0.5: the advantage of a waypoint
    # is mostly its own progress, not the noise of the next 20 random ones (with the old reward, lambda 0.5 took
    # the mean training reward to about -3 where lambda 0.95 stayed near -5.5; alone it did not save STOP).
    # Both changes were tried together; which one the success needs is not measured.
    # 4 minibatches (2 envs each), 16 gradient steps per update: with 1 minibatch the policy moved by an
    # approx_kl of 0.0005-0.002 per update with no clipped samples, and was still near uniform after 175
    # updates; with 4 the approx_kl is 0.005-0.012 and 8-17 % of the samples are clipped (av_wan, updates
    # 12-36). One run takes both cores (train.nproc 2: DD-PPO, 2 x 8 envs, 512 decisions per update). Episodes
    # are shorter now (about 11 decisions instead of 60) and every new episode costs new BRIRs and maps: on the
    # slower machine the 400 updates took 44.4 minutes (5.4-7 s per update) against 35 with the old reward.
    env: {num_scenes: 59, map_crop: 192, map_pool: 3, max_geodesic: 12.0, distance_reward_scale: 1.0,
          wrong_stop_distance_scale: 0.25}
    model: {hidden: 128, map_size: 64}
    ppo: {num_envs: 8, num_steps: 32, updates: 400, lr: 7.0e-4, clip: 0.2, minibatches: 4, gae_lambda: 0.5}
    train: {val_every: 100, val_episodes: 50, checkpoint_every: 25, max_minutes: 45, nproc: 2}
