# The paper's circle (docs/model.md section 5): three robots in a triangle follow
# c(t) = (4 sin(t/30), 4 cos(t/30)) for one lap (60 pi s), with friction
# (eq. 15, c_cu = 0.1 N m, c_v = 0.057 N m s/rad) and seeded measurement noise.
/**:
  ros__parameters:
    scenario:
      name: circle_disturbed
      duration: 188.5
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
    disturbance:
      coulomb_friction: 0.1
      viscous_friction: 0.057
    noise:
      position_stddev: 0.0005
      heading_stddev: 0.001
      wheel_speed_stddev: 0.01
      seed: 1
