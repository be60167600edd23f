"""Limits and miss policies: what turns a bad cycle into the run's one Fault (scara_hil.errors)."""
