"""The procedure around the method: observations from streams, one calibration, the
pre-mission decision (Eq. 15), the regression history, and compensation of a stream.

What the command line, the nodes and the demo share. It imports the method,
never the adapters above it (bags, database, ROS).
"""
