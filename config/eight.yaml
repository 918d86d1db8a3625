# The paper's figure-eight (docs/model.md section 5): three robots in a triangle follow
# c(t) = (5 sin(t/10), 10 cos(t/20)) for one period (40 pi s), no disturbance, no noise.
/**:
  ros__parameters:
    scenario:
      name: eight
      duration: 125.7
      control_period: 0.01
      integration_step: 0.001
    trajectory:
      type: figure_eight
      amplitude: [5.0, 10.0]
      time_scale: [10.0, 20.0]
    formation:
      robots: [robot1, robot2, robot3]
      shape: custom
      offsets_x: [0.0, -0.5, -0.5]
      offsets_y: [0.0, 0.5, -0.5]
