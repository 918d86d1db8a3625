# config/circle_push_vs.yaml with formation feedback OFF (K_F = 0): the same push on robot2,
# the same motors; the structure moves on at s = t while robot2 falls behind (docs/model.md section 2,
# formation feedback; README "Push"): compare the two for what formation feedback buys.
/**:
  ros__parameters:
    scenario:
      name: circle_push_vs_open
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
      mode: virtual_structure
    push:
      robot: robot2
      start: 20.0
      duration: 2.0
      torque: [-0.102, -0.102]
