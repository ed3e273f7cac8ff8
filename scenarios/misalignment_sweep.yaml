extends: sts1_nominal.yaml
description: >
  The hybrid-vs-classical misalignment study: the platforms' initial misalignment eps0 =
  0, 0.01, 0.1, 1 and 5 deg on every axis (all three units), each run with the three
  formulations (bet sweep scenarios/misalignment_sweep.yaml). The estimator is the same at
  every point: a priori misalignment 5 deg per axis.
estimate:
  prior_attitude_arcsec: 18000.0
sweep:
  param: sensors.platform_imu.fixed.misalignment_arcsec
  values: [[0, 0, 0], [36, 36, 36], [360, 360, 360], [3600, 3600, 3600], [18000, 18000, 18000]]
  runs: 1
