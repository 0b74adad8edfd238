# Parametric resonance, open loop, frequency sweep at 3.1 g, 16.0-19.5 Hz in 0.1 Hz steps, forward and backward
# Dissertation ch. 3.6, Figs. 3.4-3.5 (open loop). Dwell per point (30 s settle + 5 s measure) and the pluck at every point are choices
# (the dissertation reports neither); see the README, "Experiments and bags".
experiment:
  name: ch3_frequency_sweep_3p1g_open_loop
  description: Parametric resonance, open loop, frequency sweep at 3.1 g, 16.0-19.5 Hz in 0.1 Hz steps, forward and backward
  reference: Dissertation ch. 3.6, Figs. 3.4-3.5 (open loop)
  seed: 0
  controllers:
    right: {law: zero}
    left: {law: zero}
  excitation_program:
    output: shaker
    steps:
      - kind: frequency_sweep
        amplitude_g: 3.1
        start_hz: 16.0
        stop_hz: 19.5
        step_hz: 0.1
        direction: up_down
        settle_s: 30.0
        measure_s: 5.0
  plucks:
    every_step: {tail: right, strain_ue: 10.0, after_s: 0.5}
  summary:
    response: subharmonic
