# Parameters of the simulation graph (run_sim.py). Units: SI (m, s, rad).
# Every parameter is documented in docs/interfaces.md; run_sim.py writes the merged file it used
# into its --out directory.
# Only what differs from a node's defaults is set: a commented line shows a parameter at its default
# (docs/interfaces.md lists them all); uncomment it to change it.
# Keys /**/NODE apply to the node NODE in any namespace (ros2 run ... --ros-args -r __ns:=/fish2).
/**/fdm_sim_node:
  ros__parameters: {}         # every parameter at its default
    # model: fdm                 # fdm: the learned FDM (the paper's simulation); plant: the reference plant
    # robot: default             # default | slow | fast (PLANT.md, Robot variants); run_sim.py --robot
    # fdm_file: ''               # empty: the FDM shipped in fish_core for the robot
    # initial_pose: [0.10, 0.45, 0.0]
    # initial_twist: [0.0, 0.0, 0.0]
    # seed: 0
    # real_time_factor: 0.0      # 0: as fast as the controller allows; 1.0: watch it live
    # on_time_min: 0.0
    # on_time_max: 1.5

/**/path_publisher:
  ros__parameters:
    use_sim_time: true
    # path_file: ''              # empty: the paper's Bezier 90-degree right turn
    # spacing: 0.001

/**/gmpc_node:
  ros__parameters:
    use_sim_time: true
    # fdm_file: ''
    # mode: fast                 # fast: compiled, warm-started; faithful: Algorithm 1 exactly (~8 s a step)
    # horizon: 10                # Table 2
    # iterations: 1000
    # learning_rate: 0.005
    # weight_decay: 0.01
    # lookahead: 0.05
    # heading_weight: 0.0001     # m^2/rad^2 (100 mm^2/rad^2)
    # cost_weights: [5.0, 5.0, 1.0]
    # cost: lookahead            # Algorithm 1; contouring: no look-ahead to match to the robot (docs/method.md)
    # contouring_weights: [1.0, 2500.0, 2.0, 0.0]   # contour, heading, progress, action rate (docs/method.md)
    # on_time_min: 0.2
    # on_time_max: 0.9
    # initial_on_time: [0.55, 0.55]
    # warm_start: true           # fast mode only, as are cold_restart, tolerance and patience
    # cold_restart: true
    # tolerance: 0.0001
    # patience: 50
    # goal_tolerance: 0.025

/**/ilc_node:
  ros__parameters:
    use_sim_time: true
    # model_file: ''             # empty: the shipped DAgger-trained ILC (ilc_bc.pt beside it is plain BC)
    # lookahead: 0.0             # 0: the look-ahead the ILC was trained with
    # heading_weight: -1.0       # negative: the w_h the ILC was trained with
    # goal_tolerance: 0.025

/**/recorder_node:                 # run_sim.py records every run (--no-record: not)
  ros__parameters:
    use_sim_time: true         # bag time = sim time
    # storage: mcap              # or sqlite3
    # topics: unset = every topic (but /rosout, /parameter_events)
