"""The ROS-free model of the twin tails and of the simulated rig.

ROS-free model of the twin tails: the ODE, the fixed-step and batch integrators, the simulated measurement
chain, the sample-by-sample rig core and the lockstep simulation.
"""
