# The right tail controlled alone (the left tail free), exciter on the right tail at 8.8 Hz: the closed loop keeps a
# slow mode (mostly the left tail, 9.17 Hz, decaying at about 0.07 1/s), so each trial may wait up to 60 s for the
# whole rig to settle (cbc_driver docstring, Acceptance; README, Control-based continuation).
description: right tail alone controlled, exciter at 8.8 Hz (slow: the free left tail must settle)
driver:
  excitation: primary
  frequency_hz: 8.8
  exciter_gain: [1.0, 0.0]
  tails: [right]
  start_ue: 45.0
  stop_ue: 105.0
  step_ue: 15.0
  initial_forcing_g: 1.25
  max_settle_s: 60.0
model_step_ue: 2.0
