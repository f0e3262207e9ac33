# sim_node: the simulator. sim.* mirrors avgen_sim.simloop.SimConfig.
#   sim.sound_folder: a folder of WAV / FLAC / OGG files whose sounds ResetEpisode (custom mode) can use
#   republish_after: seconds (wall clock) without a valid action before the current step is published again
#   visuals_period: seconds (wall clock) between /avgen/markers + /avgen/trajectory updates (0: every step);
#     always at an episode's first and last step
#   start_episode: "<split>/<index>" to start an episode without a ResetEpisode call ("" : wait for one)
# sim_node publishes /clock; it does not use sim time itself.
sim_node:
  ros__parameters:
    sim: {grid_size: 1.0, onset_mode: steady, max_steps: 500, sample_rate: 16000, sound_folder: "", map_wall_height: 2.5}
    republish_after: 1.0
    visuals_period: 0.1
    camera_frame: camera_depth_optical_frame
    base_frame: base_link
    odom_frame: odom
    start_episode: ""
