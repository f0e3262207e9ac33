# acoustic_node: audio + odometry -> /avgen/acoustic_map. acoustic.* mirrors
# avgen_perception.acoustic_map.AcousticMapConfig.
# use_sim_time: true runs on the simulator's /clock; set it false on a robot.
acoustic_node:
  ros__parameters:
    use_sim_time: true
    frame_id: odom
    sample_rate: 16000
    acoustic: {resolution: 1.0, size: 101, crop: 20}
    sync: {tolerance: 0.02, max_jump: 2.0}
