# Basins of attraction at 17 Hz, 3.2 g (README, "Census and the five responses"): the census's settling and
# classification on a 200 x 200 grid of the (u1, u2) slice released at rest, the census_17hz preset's window.
name: basin_17hz
description: "basins at 17 Hz, 3.2 g, 200 x 200 initial strains (right, left) at rest"
case: {case: parametric, amplitude_g: 3.2, frequency_hz: 17.0}
design:
  kind: grid
  axes:
    right_strain_ue: {from: -250.0, to: 250.0, points: 200}
    left_strain_ue: {from: -700.0, to: 700.0, points: 200}
measures: [attractor_class]
chunk_points: 400
