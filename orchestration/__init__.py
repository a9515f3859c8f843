"""Co-simulation of the quadrotor plant FMU and the event-triggered controller FMU through fmpy."""

__version__ = "0.1.0"
