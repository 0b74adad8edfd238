"""DDS-Security for the rig's graph: keystores in the SROS2 layout, their checks and the secure bring-up's pieces."""
