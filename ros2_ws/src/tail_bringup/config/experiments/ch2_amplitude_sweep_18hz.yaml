# Force-response curve: amplitude sweep at 18 Hz, 2.5-3.4 g in 0.1 g steps, forward and backward.
# Dissertation ch. 2.4.3 / 2.8, Fig. 2.10 (the dissertation stepped 2.5 g -> 3.4 g). Dwell per point
# (30 s settle + 5 s measure) and the pluck at every point are choices; see the README.
experiment:
  name: ch2_amplitude_sweep_18hz
  description: Parametric resonance, amplitude sweep at 18 Hz, 2.5-3.4 g in 0.1 g steps, forward and backward
  reference: Dissertation ch. 2.8, Fig. 2.10
  seed: 0
  controllers:
    right: {law: zero}
    left: {law: zero}
  excitation_program:
    output: shaker
    steps:
      - kind: amplitude_sweep
        frequency_hz: 18.0
        start_g: 2.5
        stop_g: 3.4
        step_g: 0.1
        direction: up_down
        settle_s: 30.0
        measure_s: 5.0
  plucks:
    every_step: {tail: right, strain_ue: 10.0, after_s: 0.5}
  summary:
    response: subharmonic
