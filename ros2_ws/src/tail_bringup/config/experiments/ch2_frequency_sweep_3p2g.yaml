# Parametric resonance, frequency sweep at 3.2 g, 15.5-18.5 Hz in 0.1 Hz steps, forward and backward
# Dissertation ch. 2.7, Fig. 2.12. Dwell per point (30 s settle + 5 s measure) and the pluck at every point are choices
# (the dissertation reports neither); see the README, "Experiments and bags".
experiment:
  name: ch2_frequency_sweep_3p2g
  description: Parametric resonance, frequency sweep at 3.2 g, 15.5-18.5 Hz in 0.1 Hz steps, forward and backward
  reference: Dissertation ch. 2.7, Fig. 2.12
  seed: 0
  controllers:
    right: {law: zero}
    left: {law: zero}
  excitation_program:
    output: shaker
    steps:
      - kind: frequency_sweep
        amplitude_g: 3.2
        start_hz: 15.5
        stop_hz: 18.5
        step_hz: 0.1
        direction: up_down
        settle_s: 30.0
        measure_s: 5.0
  plucks:
    every_step: {tail: right, strain_ue: 10.0, after_s: 0.5}
  summary:
    response: subharmonic
