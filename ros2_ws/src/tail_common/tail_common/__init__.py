"""The contract of the twin-tail testbed: what every package shares, and nothing of the simulator.

The twin-tail testbed's contract: plant parameters, acquisition, rig description, segments, topics, errors,
run record and signal fits; its ros submodule holds QoS, parameter declaration, the node main and the live
collector.
"""
