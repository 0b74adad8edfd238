# Primary resonance (exciter PZTs, direct excitation) at 3.3 g, 8.0-10.0 Hz in 0.05 Hz steps, forward and
# backward, open loop. Dissertation ch. 5.2, Fig. 5.1 (the three forcing levels 0.33, 1.65, 3.3 g). The
# exciter's "g" is converted with model.exciter_force_ue_per_s2_per_g (README). Range, step, dwell
# (30 s settle + 5 s measure) are choices; see the README.
experiment:
  name: ch5_primary_sweep_3p3g
  description: Primary resonance, open loop, frequency sweep at 3.3 g (exciter), 8.0-10.0 Hz in 0.05 Hz steps, forward and backward
  reference: Dissertation ch. 5.2, Fig. 5.1
  seed: 0
  controllers:
    right: {law: zero}
    left: {law: zero}
  excitation_program:
    output: exciter
    steps:
      - kind: frequency_sweep
        amplitude_g: 3.3
        start_hz: 8.0
        stop_hz: 10.0
        step_hz: 0.05
        direction: up_down
        settle_s: 30.0
        measure_s: 5.0
  summary:
    response: primary
