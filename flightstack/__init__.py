"""flightstack: the composition of simulator and flight core — the command line, the launcher and the
in-process experiment runner. The only package that imports both `sitl` and `flightcore`."""

__version__ = "0.1.0"
