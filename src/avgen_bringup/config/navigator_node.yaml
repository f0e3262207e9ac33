# navigator_node: serves the FindSound action (/avgen/find_sound); `ros2 run avgen_bringup
# navigator_node --help` describes each parameter.
navigator_node:
  ros__parameters:
    use_sim_time: true
    episode_timeout: 300.0
    feedback_period: 0.2
