# Response-curve presets: the dissertation's theoretical figures, for the twin-tail model of this project.
#
#   response_curves PRESET      continuation (curves, bifurcations, CSV/NPZ/PNG)
#   attractor_census PRESET     census + basin map at census_points[0]   (--sweep: up/down sweeps)
#   response_overlay PRESET     theory against the full ODE (census at every census point + sweeps)
#
# Keys: case (see tail_analysis.modulation.CASES), parameter (frequency_hz | amplitude_g | gain),
# range [low, high], base (CaseConfig fields shared by the curves), curves (label + overrides, one curve
# each), optional continuation / simulation (settings overrides), start {value, x} (a point that must
# converge), census_points, sweep {from, to, step}, grid {right_ue, left_ue, points}, random_initial.
#
# Gains are in model units (docs/model.md). The dissertation's cubic-feedback gains (0.01, 0.1, 1, 10) are in
# unreported units; the presets map them by one factor, G_model = 1e-6 x G_dissertation (s/ue^2), chosen so
# that the cubic law's equivalent damping (3/8) G W^2 a^2 at ~100 ue spans Fig 5.2's linear gains (5-23 1/s).
# Linear gains (1/s), PPF gains (-), saturation gains (1/(s ue)) and absorber damping ratios are the
# dissertation's numbers. Forcing: parametric in g of base acceleration; primary in the exciter's quoted g
# (9000 ue/s^2 per g, plant_params.yaml). Where a caption gives no operating point the choice is stated.
#
# Windows: the parametric frequency responses run over 5-21 Hz, wide enough that every branch of the
# first-order theory closes inside it (through folds down to 12.4 Hz at 3.2 g) and every branch of the full
# ODE closes or leaves the potential well (its peak reaching the well edge, down to 5.1 Hz); the dissertation's
# figures show 15-21 Hz, which cut branches that are stable below 15 Hz. Primary responses exist at every
# frequency, so their branches end at the window's edges; force responses are followed up to 8 g. The plot
# states the window and how many branches it cuts. Optional keys: ode (OdeSettings: escape_factor,
# scan_step_hz, seeds_per_branch) and harmonic_balance (harmonics, samples, floquet_steps).
presets:
  fig2_11:
    description: "Fig 2.11: parametric force response at 18 Hz, open loop (k = 87)"
    case: parametric
    parameter: amplitude_g
    range: [0.0, 8.0]
    base: {frequency_hz: 18.0}
    census_points: [3.0]
    sweep: {from: 0.3, to: 4.5, step: 0.3}
  fig2_12:
    description: "Fig 2.12: parametric frequency response at 3.2 g, open loop"
    case: parametric
    parameter: frequency_hz
    range: [5.0, 21.0]
    base: {amplitude_g: 3.2}
    census_points: [16.2, 17.0, 18.0]
    sweep: {from: 15.5, to: 20.0, step: 0.1}
    random_initial: 200
  fig2_13:
    description: "Fig 2.13: parametric frequency response at 2.75 g, open loop"
    case: parametric
    parameter: frequency_hz
    range: [5.0, 21.0]
    base: {amplitude_g: 2.75}
  census_17hz:
    description: "Coexisting responses at 17 Hz, 3.2 g (ch. 2.5, five responses)"
    case: parametric
    parameter: frequency_hz
    range: [5.0, 21.0]
    base: {amplitude_g: 3.2}
    census_points: [17.0]
    grid: {right_ue: [-250.0, 250.0], left_ue: [-700.0, 700.0], points: [40, 40]}
    random_initial: 400
  census_16hz:
    description: "Coexisting responses at 16.2 Hz, 3.2 g"
    case: parametric
    parameter: frequency_hz
    range: [5.0, 21.0]
    base: {amplitude_g: 3.2}
    census_points: [16.2]
    grid: {right_ue: [-250.0, 250.0], left_ue: [-700.0, 700.0], points: [40, 40]}
    random_initial: 400
  fig3_1:
    # The caption's operating point is cut off; 17.0 Hz puts our model's subcritical pitchfork near the
    # 3.3-3.5 g of the text.
    description: "Fig 3.1: parametric force response at 17.0 Hz, cubic velocity feedback"
    case: parametric_cubic
    parameter: amplitude_g
    range: [0.0, 8.0]
    base: {frequency_hz: 17.0}
    curves:
      - {label: "(a) open loop", gain: 0.0}
      - {label: "(b) G = 1e-8 (0.01)", gain: 1.0e-8}
      - {label: "(c) G = 1e-7 (0.1)", gain: 1.0e-7}
      - {label: "(d) G = 1e-6 (1)", gain: 1.0e-6}
  fig3_2:
    description: "Fig 3.2: parametric frequency response at 3.2 g, cubic velocity feedback"
    case: parametric_cubic
    parameter: frequency_hz
    range: [5.0, 21.0]
    base: {amplitude_g: 3.2}
    curves:
      - {label: "(a) open loop", gain: 0.0}
      - {label: "(b) G = 1e-8", gain: 1.0e-8}
      - {label: "(c) G = 1e-7", gain: 1.0e-7}
      - {label: "(d) G = 1e-6", gain: 1.0e-6}
      - {label: "(e) G = 1e-5", gain: 1.0e-5}
  fig5_1:
    description: "Fig 5.1: primary frequency response, open loop, F = 0.33, 1.65, 3.3 g"
    case: primary
    parameter: frequency_hz
    range: [8.0, 10.5]
    curves:
      - {label: "(a) F = 0.33 g", amplitude_g: 0.33}
      - {label: "(b) F = 1.65 g", amplitude_g: 1.65}
      - {label: "(c) F = 3.3 g", amplitude_g: 3.3}
    census_points: [8.6, 9.2]
    sweep: {from: 8.2, to: 9.6, step: 0.05}
  fig5_2:
    description: "Fig 5.2: primary frequency response at 3.3 g, linear velocity feedback"
    case: primary_linear
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3}
    curves:
      - {label: "(a) G = 0", gain: 0.0}
      - {label: "(b) G = 5", gain: 5.0}
      - {label: "(c) G = 11", gain: 11.0}
      - {label: "(d) G = 17", gain: 17.0}
      - {label: "(e) G = 23", gain: 23.0}
  fig5_3:
    description: "Fig 5.3: primary frequency response at 3.3 g, cubic velocity feedback"
    case: primary_cubic
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3}
    curves:
      - {label: "(a) G = 0", gain: 0.0}
      - {label: "(b) G = 1e-8 (0.01)", gain: 1.0e-8}
      - {label: "(c) G = 1e-7 (0.1)", gain: 1.0e-7}
      - {label: "(d) G = 1e-6 (1)", gain: 1.0e-6}
      - {label: "(e) G = 1e-5 (10)", gain: 1.0e-5}
  fig5_4:
    description: "Fig 5.4: primary force response at 9.135 Hz, linear velocity feedback"
    case: primary_linear
    parameter: amplitude_g
    range: [0.0, 3.3]
    base: {frequency_hz: 9.135}
    curves:
      - {label: "(a) G = 0", gain: 0.0}
      - {label: "(b) G = 5", gain: 5.0}
      - {label: "(c) G = 11", gain: 11.0}
  fig5_5:
    description: "Fig 5.5: primary force response at 9.135 Hz, cubic velocity feedback"
    case: primary_cubic
    parameter: amplitude_g
    range: [0.0, 3.3]
    base: {frequency_hz: 9.135}
    curves:
      - {label: "(a) G = 0", gain: 0.0}
      - {label: "(b) G = 1e-6 (1)", gain: 1.0e-6}
      - {label: "(c) G = 1e-5 (10)", gain: 1.0e-5}
  fig6_1:
    description: "Fig 6.1: PPF at 3.3 g, absorbers at the tails' natural frequencies, G = 0.5"
    case: primary_ppf
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3, gain: 0.5, absorber_tuning: natural}
    curves:
      - {label: "(a) zeta = 0.01", absorber_damping_ratio: 0.01}
      - {label: "(b) zeta = 0.1", absorber_damping_ratio: 0.1}
      - {label: "(c) zeta = 0.2", absorber_damping_ratio: 0.2}
  fig6_3:
    description: "Fig 6.3: PPF at 3.3 g, absorbers tracking the excitation, G = 0.5"
    case: primary_ppf
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3, gain: 0.5}
    curves:
      - {label: "(a) zeta = 0.01", absorber_damping_ratio: 0.01}
      - {label: "(b) zeta = 0.1", absorber_damping_ratio: 0.1}
      - {label: "(c) zeta = 0.2", absorber_damping_ratio: 0.2}
      - {label: "(d) zeta = 0.3", absorber_damping_ratio: 0.3}
  fig6_5:
    description: "Fig 6.5: PPF at 3.3 g, tracking, zeta = 0.2, feedback gain"
    case: primary_ppf
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3, absorber_damping_ratio: 0.2}
    curves:
      - {label: "(a) G = 1", gain: 1.0}
      - {label: "(b) G = 0.5", gain: 0.5}
  fig6_7:
    description: "Fig 6.7: PPF at 3.3 g, absorber detuned from the excitation by -2, 0, +2 rad/s"
    case: primary_ppf
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3, gain: 0.5, absorber_damping_ratio: 0.2}
    curves:
      - {label: "(a) w_f = W - 2", absorber_offset_rad_s: -2.0}
      - {label: "(b) w_f = W", absorber_offset_rad_s: 0.0}
      - {label: "(c) w_f = W + 2", absorber_offset_rad_s: 2.0}
  fig6_9:
    description: "Fig 6.9: PPF force response at 9.135 Hz, tracking, G = 0.5"
    case: primary_ppf
    parameter: amplitude_g
    range: [0.0, 3.3]
    base: {frequency_hz: 9.135, gain: 0.5}
    curves:
      - {label: "(a) zeta = 0.01", absorber_damping_ratio: 0.01}
      - {label: "(b) zeta = 0.1", absorber_damping_ratio: 0.1}
  fig7_1:
    description: "Fig 7.1: saturation absorber at 3.3 g, tracking half the excitation, G = 1"
    case: primary_saturation
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3, gain: 1.0}
    curves:
      - {label: "(a) zeta = 0.01", absorber_damping_ratio: 0.01}
      - {label: "(b) zeta = 0.1", absorber_damping_ratio: 0.1}
      - {label: "(c) zeta = 0.2", absorber_damping_ratio: 0.2}
      - {label: "(d) zeta = 0.3", absorber_damping_ratio: 0.3}
  fig7_3:
    description: "Fig 7.3: saturation absorber at 3.3 g, zeta = 0.2, feedback gain"
    case: primary_saturation
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3, absorber_damping_ratio: 0.2}
    curves:
      - {label: "(a) G = 1", gain: 1.0}
      - {label: "(b) G = 0.5", gain: 0.5}
  fig7_5:
    description: "Fig 7.5: saturation absorber at 3.3 g, absorber tuned to W/2 and W/2 - 2 rad/s"
    case: primary_saturation
    parameter: frequency_hz
    range: [8.0, 10.5]
    base: {amplitude_g: 3.3, gain: 1.0, absorber_damping_ratio: 0.2}
    curves:
      - {label: "(a) w_f = W/2", absorber_offset_rad_s: 0.0}
      - {label: "(b) w_f = W/2 - 2", absorber_offset_rad_s: -2.0}
  fig7_7:
    description: "Fig 7.7: saturation force response at 9.135 Hz, zeta = 0.01, G = 1"
    case: primary_saturation
    parameter: amplitude_g
    range: [0.0, 3.3]
    base: {frequency_hz: 9.135, gain: 1.0, absorber_damping_ratio: 0.01}
