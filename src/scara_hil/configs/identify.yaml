# An identification run: the paper's rig without its disturbance (a periodic disturbance is
# indistinguishable from the arm's own torque along a periodic motion), on an exciting
# trajectory: three harmonics of a 2-s period per joint, both directions and a range of speeds
# and accelerations, so every base parameter of θ is seen by the torque.
#   scara-hil run identify --no-pacing && scara-hil identify logs/RUN
extends: paper.yaml
trials: 4
disturbance:
  periodic: {cos: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], sin: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]}
  bound: 0.0
trajectory:
  kind: fourier
  period: 2.0
  amplitude: null
  offset: [0.0, 0.3]
  cos: [[0.3, 0.1, 0.05], [-0.2, 0.15, -0.05]]
  sin: [[0.4, -0.1, 0.05], [0.3, 0.2, 0.08]]
