extends: sts1_nominal.yaml
description: >
  The paper's other data source (issue 16): the strapdown formulation (eqs. 1-2) on the
  ACIP's body rates and accelerations (170 Hz, 1 % full-scale biases, 2000 ppm, 100",
  structural modes, its own clock and lever arm), decimated to 10 Hz through a 2 / 4.5 Hz
  anti-alias FIR, with its 18 body-axis terms as states. The ACIP alone cannot hold the
  attitude through blackout (0.1 deg/s roll-bias 1-sigma, tracking from 1360 s), so the
  scenario takes the analysts' way: the ACIP terms calibrated against the IMU-derived body
  data on the quiescent window before the first roll, their covariance the BET's prior.
  `--set estimate.acip_calibration=none` gives the ACIP alone; `--set
  estimate.dynamic_data=imu` the IMU BET on the same flight.
sensors:
  acip:
    enabled: true
estimate:
  dynamic_data: acip
  acip_calibration: imu_window
