# Basins of attraction at 17 Hz, 3.2 g (README, "Census and the five responses"): the census's settling and
# classification on a 200 x 200 grid of the (u1, u2) slice released at rest, the census_17hz preset's window.
# RK4 at 2.5 ms (the census tests' step; inside minimum_rate_hz's fidelity limit at 3.2 g): 40 000 trajectories.
name: basin_17hz
description: "basins at 17 Hz, 3.2 g, 200 x 200 initial strains (right, left) at rest"
case: {case: parametric, amplitude_g: 3.2, frequency_hz: 17.0}
design:
  kind: grid
  axes:
    right_strain_ue: {from: -250.0, to: 250.0, points: 200}
    left_strain_ue: {from: -700.0, to: 700.0, points: 200}
measures: [attractor_class]
simulation: {step_s: 0.0025}
chunk_points: 400
