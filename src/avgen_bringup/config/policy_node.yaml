# policy_node: checkpoint is a file or a shipped model name (av_nav, av_wan, av_gen).
# use_sim_time: true runs on the simulator's /clock; set it false on a robot.
policy_node:
  ros__parameters:
    use_sim_time: true
    checkpoint: av_gen
    seed: 0
    threads: 1
    device: cpu  # where the network runs: cpu, cuda, cuda:N or auto
    frame_id: odom
    sample_rate: 16000
