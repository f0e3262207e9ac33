# planner_node: waypoints -> actions. planner.* mirrors avgen_planner.planner.PlannerConfig, decision.* its
# DecisionConfig (retry_after: seconds of wall clock before an unanswered decision request is repeated).
# use_sim_time: true runs on the simulator's /clock; set it false on a robot.
planner_node:
  ros__parameters:
    use_sim_time: true
    frame_id: odom
    planner: {grid_size: 1.0, lattice_radius: 10, max_actions: 10, agent_radius: 0.0,
      bump_memory: true, seed: 0}
    decision: {retry_after: 2.0}
    sync: {tolerance: 0.02, max_jump: 2.0}
