# Parametric resonance with cubic velocity feedback on both tails, frequency sweep at 3.1 g.
# Dissertation ch. 3.6, Figs. 3.4-3.5 (closed loop). The controllers act from the start of the sweep,
# as in the experiment: with the default actuator authority (README, Actuator authority) cubic feedback
# holds the trivial response when it acts from the start, but cannot pull down a large parametric
# response that was allowed to build up first (tests/test_closed_loop.py). The gain is the
# controller's calibrated default (README, Controllers); dwell and plucks as in the open-loop preset.
experiment:
  name: ch3_frequency_sweep_3p1g_closed_loop
  description: Parametric resonance, cubic velocity feedback, frequency sweep at 3.1 g, 16.0-19.5 Hz, forward and backward
  reference: Dissertation ch. 3.6, Figs. 3.4-3.5 (closed loop)
  seed: 0
  controllers:
    right: {law: cubic_velocity, enabled: true, cubic_velocity.gain_s_per_ue2: 1.0e-4}
    left: {law: cubic_velocity, enabled: true, cubic_velocity.gain_s_per_ue2: 1.0e-4}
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
