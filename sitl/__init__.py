"""The simulated quadrotor: the paper's nonlinear 6-DoF model, rotors, disturbances and sensors.

This package never imports `flightcore`: the simulator and the onboard software meet only over MAVLink
(or, for the in-process experiments, through the composition package `flightstack`).
"""
