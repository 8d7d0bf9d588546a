"""The onboard flight software: controllers, mixer, trajectories (and, later, commander, missions, params).

A pure core that knows the world only through its inputs; it never imports `sitl`.
"""
