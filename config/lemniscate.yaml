# The paper's triangle of three robots on a lemniscate of Bernoulli of half-width 4 m, one lap
# every 2 pi 20 s: x = 4 cos(u) / (1 + sin(u)^2), y = 4 sin(u) cos(u) / (1 + sin(u)^2),
# u = t/20 - pi/2, starting at the crossing point heading -45 degrees, right lobe first
# (counter-clockwise), then the left lobe (clockwise), for one lap (40 pi s). No disturbance,
# no noise. The tightest turn (radius a/3 = 1.33 m at the lobes' tips) turns each way once, so
# each follower is the inner robot once; the slowest slot still moves at >= 0.13 m/s.
/**:
  ros__parameters:
    scenario:
      name: lemniscate
      duration: 125.7
      control_period: 0.01
      integration_step: 0.001
    trajectory:
      type: lemniscate
      amplitude: [4.0, 0.0]
      time_scale: [20.0, 0.0]
    formation:
      robots: [robot1, robot2, robot3]
      shape: triangle
      size: 0.5
