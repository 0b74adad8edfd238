"""Bring-up of the twin-tail rig's node graph: specs, graphs, recorded runs, experiments, the main job.

Bring-up of the twin-tail rig's node graph: typed graph specs, in-process and multi-process graphs, recorded
runs, experiments and their presets, the main job and launch files.
"""
