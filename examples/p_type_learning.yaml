# The paper's experiment with a user's controller (examples/p_type_learning.py) instead of the
# paper's: run from the repository's root, `scara-hil run examples/p_type_learning.yaml`.
extends: ../configs/paper.yaml
trials: 10

controller:
  class: "examples.p_type_learning:PTypeLearning"
  params: {gain: [20.0, 5.0], stiffness: [400.0, 100.0], damping: [40.0, 8.0]}
