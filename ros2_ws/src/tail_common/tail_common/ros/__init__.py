"""The contract's ROS side: QoS, stamps, parameter declaration, the node main, the live collector."""
