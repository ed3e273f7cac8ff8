extends: sts1_nominal.yaml
description: >
  The paper's Fig. 8 data gap: every IMU downlist lost for 7 s, 1305–1312 s, during the
  first roll reversal (1300 s). Scored against the same run without the gap.
sensors:
  platform_imu:
    gaps:
      - {start_s: 1305.0, length_s: 7.0}
