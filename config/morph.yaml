# A formation that changes shape and size on the way: the paper's three robots start in the
# triangle (size 0.5 m: followers at (-0.5, +-0.5)) on the paper's circle
# c(t) = (4 sin(t/30), 4 cos(t/30)) and, between structure times 60 s and 90 s, morph (quintic
# smoothstep, zero slot acceleration at both ends) into a column behind the leader with 0.7 m
# spacing (line: (-0.7, 0), (-1.4, 0)), which they keep to the end of the lap (60 pi s). No
# disturbance, no noise. During the morph robot2 and robot3 stay >= 0.57 m apart and every
# slot keeps moving forward (>= 0.09 m/s).
/**:
  ros__parameters:
    scenario:
      name: morph
      duration: 188.5
      control_period: 0.01
      integration_step: 0.001
    trajectory:
      type: circle
      amplitude: [4.0, 4.0]
      time_scale: [30.0, 30.0]
    formation:
      robots: [robot1, robot2, robot3]
      shape: triangle
      size: 0.5
      morph_shape: line
      morph_size: 0.7
      morph_start: 60.0
      morph_duration: 30.0
