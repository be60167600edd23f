"""A user's controller for scara-hil: PD plus a plain P-type learning law (Arimoto's), the
simplest iterative learning control, in place of the paper's. Use it with

    controller:
      class: "examples.p_type_learning:PTypeLearning"
      params: {gain: [20.0, 5.0]}

(examples/p_type_learning.yaml; run from the repository's root, or put this file on PYTHONPATH).

Each period the feedforward of slot j learns from the error its torque first reaches,
u⁺[j] = u[j] + γ z[j + lead] with z = ė + a e and lead = 1 + the rig's command delay: the same
sampled-data pairing the paper's controller uses (README, "How the paper is implemented").
"""
import numpy as np

from scara_hil.control import TorqueComponents


class PTypeLearning:
    def __init__(self, experiment, input_delay=0, gain=(20.0, 5.0), stiffness=(400.0, 100.0), damping=(40.0, 8.0)):
        self.m, self.lead = experiment.samples_per_trial, 1 + input_delay
        self.a = experiment.controller.a
        self.gain, self.kp, self.kd = (np.asarray(x, float) for x in (gain, stiffness, damping))
        self.u = np.zeros((self.m, 2))          # the learned feedforward, one value per slot
        self.zero = np.zeros(2)

    def step(self, k, q, qd, q_des, qd_des, qdd_des):
        e, ed = q_des - q, qd_des - qd
        z = ed + self.a * e
        if k >= self.lead:
            self.u[(k - self.lead) % self.m] += self.gain * z
        feedback = self.kp * e + self.kd * ed
        learned = self.u[k % self.m].copy()
        return TorqueComponents(feedback, self.zero, learned, feedback + learned, z)

    def learning_state(self, j):
        return 0.0, np.zeros(10), self.u[j].copy()
