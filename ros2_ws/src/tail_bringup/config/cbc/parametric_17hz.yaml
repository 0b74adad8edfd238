# The parametric case of issue 14: the shaker at 17 Hz (response at 8.5 Hz), both tails free and controlled, the
# unstable nontrivial branch that leaves the subcritical pitchfork of the trivial response (3.263 g in the full
# ODE). It is the in-phase, left-dominant mode (left about three times right), so the continuation parameter is
# the left tail's amplitude (README, Control-based continuation: the parametric case).
description: shaker at 17 Hz, the unstable branch from the subcritical pitchfork (parameter the left tail)
driver:
  excitation: parametric
  frequency_hz: 17.0
  tails: [left, right]
  start_ue: 15.0
  stop_ue: 60.0
  step_ue: 5.0
  initial_forcing_g: 3.26
  max_step: 0.5
model_step_ue: 2.0
