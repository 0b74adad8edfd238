"""Training of the chapter-4 neurocontroller: emulator and controller networks from simulated runs of the model."""
