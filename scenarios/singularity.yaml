extends: sts1_nominal.yaml
description: >
  The nominal platform (REFSMMAT) turned so that the orbit normal is platform y: the
  platform-to-body 3-2-1 pitch then sweeps to 88.9 deg (89.8 deg on the standard-atmosphere trajectory before the non-standard default) (through the Euler
  singularity of the paper's eq. 3). Processed with the Euler path, which warns; the
  rotation path (RotationSpline) is scored beside it.
sensors:
  platform_imu:
    refsmmat_euler_zyx_deg: [-61.1157, -28.425, 107.697]
preprocess:
  attitude_path: euler
