"""The plant simulator node of the twin-tail testbed (the simulated rig on the ROS graph)."""
