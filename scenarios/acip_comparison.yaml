extends: sts1_nominal.yaml
description: >
  The paper's Figs. 5-6: the body-mounted ACIP (170 Hz, 1 % of full scale errors,
  structural modes) thinned to 50 Hz and compared with the IMU-derived strapdown data
  (mean and standard deviation of IMU - ACIP per axis over the entry).
sensors:
  acip:
    enabled: true
    thin_to_hz: 50.0
