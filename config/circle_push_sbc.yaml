# The paper's circle with the shove of config/circle_push_vs.yaml on a follower, under
# leader-follower (separation-bearing, SBC) control: robot2 and robot3 track slots at their
# offsets from robot1's measured odometry (separation 0.707 m, bearings +-135 deg from robot1's
# heading); robot1 tracks its virtual-structure slot. Same motors (0.1 N m per wheel) and push
# (braking 0.102 N m on both wheels of robot2 for 2 s from t = 20 s). No formation feedback
# (the leader never waits: nothing in SBC tells it a follower lags), no noise, no friction.
/**:
  ros__parameters:
    scenario:
      name: circle_push_sbc
      duration: 60.0
      control_period: 0.01
      integration_step: 0.001
    trajectory:
      type: circle
      amplitude: [4.0, 4.0]
      time_scale: [30.0, 30.0]
    formation:
      robots: [robot1, robot2, robot3]
      shape: custom
      offsets_x: [0.0, -0.5, -0.5]
      offsets_y: [0.0, 0.5, -0.5]
      feedback_gain: 0.0
    robot:
      max_wheel_torque: 0.1
    controller:
      mode: leader_follower
    push:
      robot: robot2
      start: 20.0
      duration: 2.0
      torque: [-0.102, -0.102]
