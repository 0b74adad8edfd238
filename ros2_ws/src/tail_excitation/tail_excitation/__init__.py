"""Excitation programs and the excitation generator node.

Excitation programs (sines, sweeps, random input, plucks, hammer hits, controller events) and the excitation
generator node that publishes them as segments.
"""
