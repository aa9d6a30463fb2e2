"""runlab: human motion capture to natural walking and running for the Unitree G1."""

__version__ = "0.1.0"
