"""The figures of one trial (one period of the motion): their columns, the spectrum's vibration
measure and the row computed from a trial's records. Below both the loop and the simulator;
importing the columns alone loads no numba (what reads a summary needs only their names)."""
