# The paper's circle with a shove on a follower, virtual structure WITH formation feedback
# (compare config/circle_push_sbc.yaml: the same run under leader-follower control, and
# config/circle_push_vs_open.yaml: the virtual structure without formation feedback).
# The motors are limited to 0.1 N m per wheel (8 N of thrust with 25 mm wheels: 2.7 m/s^2 for
# this 3 kg robot; the circle needs about 0.1 mN m once under way). From t = 20 s, for 2 s, robot2 (R_F1) gets
# braking torques of 0.102 N m on both wheels: 2 % more than its motors can give, so no
# controller can hold it on its slot; it slows down (about 0.05 m/s^2) but keeps moving forward.
# A weaker push is rejected by the CTC within 0.3 s whatever the formation does (its error
# then depends only on the pushed robot's own loop); a stronger one drives robot2 backwards,
# which a structure that only waits (ds/dt >= 0) cannot follow.
# Formation feedback K_F = 100 1/m: ds/dt = 1 / (1 + K_F E), E = sum_i |p_i - p_i,d|: the
# structure, and with it robot1 and robot3, slows down to wait for robot2. No noise, no
# friction, so the push is the only disturbance; 60 s leave 38 s to recover.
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
      feedback_gain: 100.0
    robot:
      max_wheel_torque: 0.1
    controller:
      mode: virtual_structure
    push:
      robot: robot2
      start: 20.0
      duration: 2.0
      torque: [-0.102, -0.102]
