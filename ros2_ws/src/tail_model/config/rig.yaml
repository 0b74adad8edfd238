# How the simulated rig is run and measured (the identified model is in plant_params.yaml).
# ROS 2 parameter-file layout; every field must be present when passed as rig_file:=.
/**:
  ros__parameters:
    sample_rate_hz: 2000.0          # the DSP's 0.5 ms sample period (ch. 5.5)
    integrator_substeps: 1          # RK4 steps per sample; see README "Integrator accuracy"
    seed: 0                         # measurement-noise seed
    clamped_tail: none              # none | right | left: hold one tail fixed to identify the other (ch. 2.4.3)
    initial_strain_ue: [0.0, 0.0]   # (right, left)
    initial_velocity_ue_per_s: [0.0, 0.0]
    escape_margin: 1.25             # escape = |u| beyond 1.25 x the softening well's edge
    max_base_accel_g: 10.0          # shaker limit (the plant clips beyond it), sets the step-size check
    max_pzt_voltage_v: 200.0        # PZT amplifier output limit, +/- (every controller limit must be within it)
    max_pzt_slew_v_per_s: 100000.0  # PZT amplifier slew limit (the plant slew-limits each sample beyond it)
    strain_gage:                    # quarter bridge + conditioner, eq 7.40
      excitation_v: 10.0
      amplifier_gain: 1000.0
      gage_factor: 2.12
      noise_rms_v: 0.001            # 1 mV rms = 0.19 ue
      full_scale_v: 10.0            # clips at +/- 1887 ue
    acquisition_filter:             # "multiple channel filter set at 100 Hz low pass" (ch. 2.2)
      cutoff_hz: 100.0
      order: 2                      # Butterworth; 0 = off
    accelerometer_noise_rms_g: 0.002
