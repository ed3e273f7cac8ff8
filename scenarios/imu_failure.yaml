extends: sts1_nominal.yaml
description: >
  IMU 2 (the preferred unit) fails mid-entry: a 2.5 mg accelerometer-bias step on its x
  axis at 1000 s. The tri-redundant comparison must exclude it (IMU 1 takes over) and the
  BET must stay within 10 % of the no-failure case.
sensors:
  platform_imu:
    failures:
      - {unit: 2, term: accel_bias_ug, time_s: 1000.0, kind: step, value: [2500.0, 0.0, 0.0]}
