# Parameters of the calibration graph (launch/calibration.launch.py). SI units: m, rad, s.
# Every parameter is documented in msg_docs/nodes.md; these are the defaults for the digital
# twin in real time. On the machine: joint_state_node.source can, tracker_bridge.source tcp.
# The robot, the same for the three nodes: a built-in name (roof_bolter, kuka_lbr_iiwa_7_r800),
# a YAML description (share/calib_ros/config/roof_bolter.yaml is the built-in roof bolter: copy
# it and set your machine's joint limits) or a URDF file with base_link/tip_link; a launch file
# may pass the URDF text as robot_description instead.
joint_state_node:
  ros__parameters:
    robot: roof_bolter
    source: twin                  # twin | csv | can
    rate_hz: 50.0
    real_time_factor: 1.0
    seed: 0
    twin_config: ''               # empty: the default twin (calib_ros/data/twin_default.yaml)
    n_poses: 80
    repeats: 6
    plan_file: ''
    move_s: 2.0
    settle_s: 0.5
    dwell_s: 1.5
    wait_for_subscribers: 2       # the calibrator and the tracker bridge
    start_delay_s: 0.5
    after_plan: hold              # stop | hold | fresh
    can_interface: socketcan
    can_channel: can0
    can_map: ''

tracker_bridge:
  ros__parameters:
    robot: roof_bolter            # the twin's robot (source twin)
    source: twin                  # twin | tcp | csv
    frame_id: base_link
    tracker_to_base_translation: [0.0, 0.0, 0.0]     # python -m calib_ros register writes
    tracker_to_base_rotation: [0.0, 0.0, 0.0, 1.0]   # these two (x, y, z, w)
    seed: 0
    twin_config: ''
    rate_hz: 20.0
    wait_for_subscribers: 1       # the calibrator
    tcp_host: 127.0.0.1
    tcp_port: 5000
    line_format: xyz              # xyz | txyz
    units: m                      # m | mm

calibrator:
  ros__parameters:
    robot: roof_bolter
    frame_id: base_link
    dwell_s: 1.0
    joint_tolerance: 0.0002
    point_tolerance: 0.0005
    min_points: 5
    max_point_lag_s: 0.5
    auto_capture: true
    method: elga-relm             # elga-relm | elga | lm | lm-relm | elga-lm-relm | adjoint-* | auto
    estimate_base: false          # points in the tracker's frame: fit the base-from-tracker too
    estimate_tool: false          # fit the target's offset on the flange too (adjoint-*, auto)
    publish_rate_hz: 50.0         # corrected/nominal poses per second; 0: for every joint state
    input_thread: true            # inputs on a thread of their own (false: through the executor)
    input_poll_hz: 0.0            # > 0: take queued inputs at this rate from the executor instead
    max_stamp_future_s: 60.0      # 0 disables: for a twin running faster than real time
    seed: 0
    elga_pop_size: 30
    elga_generations: 50
    relm_hidden_nodes: 140
    relm_lambda: 1.0
    relm_activation: sigmoid
    relm_inputs: cv               # position (the paper), position+joints, or cv: chosen by CV
    paper_stages: false           # true: elga* exactly as the paper (no CV stage gate)
    test_fraction: 0.2
    min_samples: 30
    pose_tolerance: 0.02
