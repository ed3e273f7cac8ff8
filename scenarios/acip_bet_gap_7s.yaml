extends: acip_bet.yaml
description: >
  acip_bet with the paper's 7 s data gap (1305-1312 s, during the first roll reversal at
  1300 s) applied to both sources: every IMU downlist and every ACIP sample lost. The ACIP
  BET bridges its gap with a cubic spline through the samples around it (rates and
  accelerations); the IMU's accumulated data carry the velocity and attitude across.
  `--set estimate.dynamic_data=imu` gives the IMU BET on the same gapped flight.
sensors:
  platform_imu:
    gaps:
      - {start_s: 1305.0, length_s: 7.0}
  acip:
    gaps:
      - {start_s: 1305.0, length_s: 7.0}
