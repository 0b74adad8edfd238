# Cubic velocity feedback from the start against the excitation level: parametric resonance at 18 Hz (the main
# job's), the right tail plucked by 5 ue, both tails controlled. Suppression (closed / open-loop amplitude),
# steady peak voltage and mean power, settling time; the actuator-authority boundary is the 200 V contour.
name: cubic_gain_map
description: "cubic velocity feedback G x shaker level F, 18 Hz, 5 ue pluck"
case: {case: parametric_cubic, frequency_hz: 18.0, amplitude_g: 3.0, gain: 1.0e-4}
design:
  kind: grid
  axes:
    gain: {from: 1.0e-7, to: 1.0e-3, points: 41, spacing: log}
    amplitude_g: {from: 1.0, to: 4.0, points: 31}
measures: [steady_amplitude, suppression, peak_voltage, mean_power, settling_time]
run: {settle_s: 26.0, measure_s: 4.0, pluck_ue: 5.0, pluck_tail: right}
chunk_points: 93
