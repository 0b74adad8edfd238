# Does the identification's 95 % interval cover the true value 95 % of the time? (README, Identification)
# The plan's three experiments (noise on) for every seed, for the identified ("default") tails and for every
# parameter moved by 20 % in mixed directions (tests/helpers/identification_rig.py's PERTURBED). Seeds step by
# 3: a point's experiments use rig seeds s, s + 1, s + 2, so no two points share a noise stream.
name: identification_coverage
description: "identification interval coverage over noise seeds, default and perturbed tails"
plants:
  default: {}
  perturbed:
    scale: {right.natural_frequency_hz: 1.2, right.linear_damping_per_s: 0.8, right.quadratic_damping_per_ue: 1.2,
            right.cubic_stiffness_per_s2_ue2: 0.8, right.parametric_gain_per_s2_g: 1.2,
            left.natural_frequency_hz: 0.8, left.linear_damping_per_s: 1.2, left.quadratic_damping_per_ue: 0.8,
            left.cubic_stiffness_per_s2_ue2: 1.2, left.parametric_gain_per_s2_g: 0.8, coupling_per_s2: 1.2}
design:
  kind: grid
  axes:
    seed: {first: 0, count: 1000, step: 3}
    plant: {values: [default, perturbed]}
measures: [identification_estimates]
chunk_points: 16
