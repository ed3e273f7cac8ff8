extends: sts1_nominal.yaml
description: >
  sts1_nominal flown with jet-like roll control (issue 10): the first roll and the four
  reversals at 5 deg/s with on/off stability-axis roll acceleration of +-1.5 deg/s^2
  (phase-plane law, 0.5 deg attitude deadband, 40 ms minimum on-time, rate deadband by
  default 0.1 deg/s or a x min_on_time_s, whichever is larger), so the truth has
  angular-acceleration steps the 1 Hz downlist cannot follow, and limit-cycle pulses
  between the reversals.
truth:
  attitude_control: rcs
  rcs:
    roll_accel_limit_deg_s2: 1.5
    attitude_deadband_deg: 0.5
    min_on_time_s: 0.04
