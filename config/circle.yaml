# The paper's circle (docs/model.md section 5): three robots in a triangle follow
# c(t) = (4 sin(t/30), 4 cos(t/30)) for one lap (60 pi s), no disturbance, no noise.
/**:
  ros__parameters:
    scenario:
      name: circle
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
