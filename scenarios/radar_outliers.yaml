extends: sts1_nominal.yaml
description: >
  1 % of the radar measurements carry a 50-sigma error (random sign). The NIS gate and the
  post-fit screening must reject every one and no good measurement.
sensors:
  tracking:
    outlier_fraction: 0.01
    outlier_sigma_factor: 50.0
    outlier_mode: fixed
