# Identified parameters of the 1/16-scale F-15 twin tails (dissertation ch. 2; docs/model.md).
# Units are in the names. ROS 2 parameter-file layout: pass it to the plant simulator as
# model_file:=<this file>, or read it offline with tail_common.parameters.load_plant_parameters.
/**:
  ros__parameters:
    right:
      natural_frequency_hz: 9.135          # hammer test, ch. 2.3
      linear_damping_per_s: 0.01357        # mu1, nonlinear fit, ch. 2.4.3
      quadratic_damping_per_ue: 3.157e-4   # mu3
      cubic_stiffness_per_s2_ue2: -3.675e-2  # alpha1 (softening)
      parametric_gain_per_s2_g: 161.549    # eta1
      actuator_gain_ue_per_s2_v: 100.0     # K1: not reported; see README "Actuator authority"
    left:
      natural_frequency_hz: 9.05
      linear_damping_per_s: 0.01856
      quadratic_damping_per_ue: 1.958864e-4
      cubic_stiffness_per_s2_ue2: -2.977e-3
      parametric_gain_per_s2_g: 275.129
      actuator_gain_ue_per_s2_v: 100.0
    coupling_per_s2: 87.0                  # k, ch. 2.5
    exciter_force_ue_per_s2_per_g: 9000.0  # implied by Fig 5.4 (docs/model.md)
