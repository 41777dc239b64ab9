"""Simulator of the paper's three airframes: dynamics, scenarios, MAVLink and log output.

The simulator knows nothing of the classifier; it produces canonical 12-state
trajectories (see :mod:`sim.state`) and the bytes a real vehicle would send.
"""
