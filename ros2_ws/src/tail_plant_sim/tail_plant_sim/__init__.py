"""Twin-tail buffet testbed: the simulated rig (plant model, sensors, excitation) and its ROS 2 nodes.

ROS-free modules: :mod:`config`, :mod:`parameters`, :mod:`model`,
:mod:`integrator`, :mod:`sensors`, :mod:`segments`, :mod:`excitation`,
:mod:`rig`, :mod:`simulation`. Nodes: :mod:`plant_node`, :mod:`excitation_node`.
"""

__version__ = "0.1.0"
