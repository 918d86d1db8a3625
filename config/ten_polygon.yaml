# Ten robots on the vertices of a regular decagon of circumradius 1.0 m, its centre on a circle
# of radius 8 m: c(t) = (8 sin(t/30), 8 cos(t/30)) for one lap (60 pi s), no disturbance, no
# noise. robot1 sits at the decagon's front vertex (1, 0), the others counter-clockwise every
# 36 degrees (structure frame, x forward, y left). Neighbours are 2 sin(18 deg) = 0.62 m apart;
# the innermost slot (1 m towards the centre) still moves at 7/8 of the centre's 0.27 m/s.
# Twenty-one node processes in the one-process-per-node graph: `launch --composed` is faster.
/**:
  ros__parameters:
    scenario:
      name: ten_polygon
      duration: 188.5
      control_period: 0.01
      integration_step: 0.001
    trajectory:
      type: circle
      amplitude: [8.0, 8.0]
      time_scale: [30.0, 30.0]
    formation:
      robots: [robot1, robot2, robot3, robot4, robot5, robot6, robot7, robot8, robot9, robot10]
      shape: polygon
      size: 1.0
