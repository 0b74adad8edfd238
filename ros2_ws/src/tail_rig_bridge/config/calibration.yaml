# Calibration of the rig behind the real-time target (tail_rig_bridge.calibration.RigCalibration).
# Every field must be present. The gage bridge is the dissertation's (eq 7.40: 188.7 ue per conditioner volt);
# accelerometer sensitivity, force-monitor scale and amplifier gain are typical values (not reported there):
# replace them with your rig's.
/**:
  ros__parameters:
    sample_rate_hz: 2000.0
    acquisition_filter:
      cutoff_hz: 100.0
      order: 2
    clamped_tail: none
    strain_gage:
      excitation_v: 10.0
      amplifier_gain: 1000.0
      gage_factor: 2.12
      noise_rms_v: 0.001
      full_scale_v: 10.0
    accelerometer_v_per_g: 0.1
    force_ue_per_s2_per_v: 10000.0
    pzt_amplifier_gain: 20.0
    dac_full_scale_v: 10.0
    max_pzt_voltage_v: 200.0
    max_pzt_slew_v_per_s: 100000.0
    max_base_accel_g: 10.0
