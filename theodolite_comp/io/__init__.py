"""Bags: reading the CONTRACT topics into series, writing compensated output, and the
message definitions registered in rosbags (no ROS needed)."""
