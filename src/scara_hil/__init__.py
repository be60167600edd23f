"""scara-hil: the adaptive optimal learning controller of Kuc et al. on a two-joint SCARA."""

__version__ = "0.1.0"
