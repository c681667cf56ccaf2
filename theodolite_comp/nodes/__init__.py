"""The ROS 2 nodes: thin adapters between DDS and the method modules."""
