# The paper's circle with a shove on a follower, virtual structure WITH formation feedback
# (compare config/circle_push_sbc.yaml: the same run under leader-follower control).
# robot2 (R_F1) gets braking torques of 2 N m on both wheels for 2 s from t = 20 s. The CTC is
# stiff (K_p = 900, outer gain 10 1/s): 0.3 N m moves robot2 only about 4 mm off its slot (edge
# errors under 3 mm, inside the 1 cm band); 2 N m makes it fall about 3 cm behind (edge errors
# about 1.9 cm) while the motors stay unsaturated (no torque limit) and the loop linear and
# stable. No noise, no friction, so the push
# is the only disturbance; 60 s leave 38 s to recover.
# Formation feedback K_F = 20 1/m: ds/dt = 1 / (1 + K_F E); the 3 cm lag slows the structure to
# about 0.6 of real time during the push, the start transient (E of a few mm) to about 0.9.
/**:
  ros__parameters:
    scenario:
      name: circle_push_vs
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
      feedback_gain: 20.0
    controller:
      mode: virtual_structure
    push:
      robot: robot2
      start: 20.0
      duration: 2.0
      torque: [-2.0, -2.0]
