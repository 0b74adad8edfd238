# The primary-resonance S-curve of issue 14 (the cbc_driver node's default run, PRIMARY_S_CURVE):
# exciter on the right tail at 8.8 Hz, both tails on the cbc law, reference amplitude 20 .. 125 ue.
description: right tail, exciter at 8.8 Hz, both tails controlled (folds near 63 and 99 ue)
driver:
  excitation: primary
  frequency_hz: 8.8
  exciter_gain: [1.0, 0.0]
  tails: [right, left]
  start_ue: 20.0
  stop_ue: 125.0
  step_ue: 5.0
  initial_forcing_g: 0.6
sweep:
  start_g: 0.6
  stop_g: 1.6
  step_g: 0.1
  settle_s: 30.0
  measure_s: 2.0
model_step_ue: 2.0
