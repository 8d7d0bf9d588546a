"""The paper's §IV experiments, in one process: physics and controller coupled without sockets."""
