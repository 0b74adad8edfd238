"""Offline analysis and design on the model of the twin tails.

Offline analysis and design on the model: modulation equations, continuation and bifurcations, attractor
census, closed-loop batch studies, sweep summaries, neurocontroller training.
"""
