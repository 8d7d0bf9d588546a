"""Shared leaf of flightstack: numeric backends, frames and the airframe record.

Both the simulator (`sitl`) and the onboard software (`flightcore`) import this package; it imports
nothing else of the project, so the two sides stay decoupled while sharing one definition of each
convention (frames, sign-preserving powers, the physical description of the vehicle).
"""
