# Five robots in a wedge on the paper's figure-eight: c(t) = (5 sin(t/10), 10 cos(t/20)) for
# one period (40 pi s), no disturbance, no noise. formation.shape wedge, size 0.5 m: robot1
# leads at (0, 0), robot2/robot3 at (-0.5, +-0.5), robot4/robot5 at (-1.0, +-1.0) (structure
# frame, x forward, y left). Closest pair 0.71 m apart; the slowest (inner rear) slot still
# moves at >= 0.23 m/s where the figure-eight turns tightest (checked by sampling the slots).
/**:
  ros__parameters:
    scenario:
      name: five_wedge
      duration: 125.7
      control_period: 0.01
      integration_step: 0.001
    trajectory:
      type: figure_eight
      amplitude: [5.0, 10.0]
      time_scale: [10.0, 20.0]
    formation:
      robots: [robot1, robot2, robot3, robot4, robot5]
      shape: wedge
      size: 0.5
