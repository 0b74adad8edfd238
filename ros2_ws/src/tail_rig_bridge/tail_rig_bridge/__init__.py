"""The rig bridge: the graph on a real rig through a real-time target over UDP, and an emulated target."""
