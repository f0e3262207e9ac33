# occupancy_node: depth + odometry -> /avgen/occupancy. Keys mirror avgen_perception.occupancy.OccupancyConfig
# (map.*) and avgen_sim.depth.DepthCamera (camera.*); the training configs use the same names.
# use_sim_time: true runs on the simulator's /clock; set it false on a robot.
occupancy_node:
  ros__parameters:
    use_sim_time: true
    frame_id: odom
    map:
      cell_size: 0.1
      local_cells: 31
      global_cells: 400
      crop_cells: 200
      obstacle_band: [0.2, 1.5]
      max_depth: 3.1
      pixel_stride: 1
      fusion: average
      obstacle_threshold: 0.5
    camera: {width: 128, height: 128, hfov_deg: 90.0, sensor_height: 1.25, max_range: 10.0,
      min_range: 0.0}
    sync: {tolerance: 0.02, max_jump: 2.0}
