name: sts1_nominal
description: >
  STS-1-like entry to Edwards AFB on 1981-04-14. Time origin 17:42:30 UTC (63750 s past
  midnight, as in the paper); entry interface (400,000 ft) at t = 450 s north-east of
  Wake Island heading ENE, first roll (left) at t = 710 s, roll reversals at 1300, 1590,
  1780 and 1895 s, coast crossing near Big Sur at Mach ~8.5, ending subsonic at 3 km
  about 73 km north-north-east of Edwards at t = 2275.0 s (touchdown not flown; through
  the non-standard default atmosphere and wind of truth.atmosphere).
seed: 1
epoch_utc: "1981-04-14T17:42:30"
dut1_s: 0.0
truth:
  step_s: 0.008333333333333333     # 120 Hz
  guidance_period_s: 0.1
  entry_interface:
    time_s: 450.0                  # s past the epoch: EI 7.5 min after the time origin
    altitude_m: 121920.0           # 400,000 ft above the WGS-84 ellipsoid
    speed_mps: 7450.0              # Earth-relative
    flight_path_deg: -1.2          # Earth-relative
    heading_deg: 62.0              # Earth-relative azimuth from true north
    latitude_deg: 21.0             # geodetic
    longitude_deg: 168.5           # east
  alpha_schedule:
    mach:      [0.3, 0.9, 2.0, 3.0, 5.0, 8.0, 10.0, 12.0, 30.0]
    alpha_deg: [9.0, 9.0, 12.0, 14.0, 20.0, 30.0, 36.0, 40.0, 40.0]
  bank:
    first_roll_s: 710.0
    first_direction: left
    magnitude_time_s: [710.0, 1300.0, 1600.0, 1900.0, 2000.0, 2100.0, 2400.0]
    magnitude_deg:    [63.0, 58.0, 53.0, 45.0, 20.0, 5.0, 0.0]
    reversal_times_s: [1300.0, 1590.0, 1780.0, 1895.0]
    roll_rate_deg_s: 5.0
  end:
    altitude_m: 3000.0             # first sample at or below 3 km (subsonic there)
    max_time_s: 3000.0             # safety: error if not reached by then
sensors:
  tracking:
    # Three C-band radars along the last third of the ground track (the coast to Edwards).
    # Blackout: nothing in the first half of the entry (EI 450 s, end ~2267 s, half ~1359 s).
    start_s: 1360.0
    sample_rate_hz: 1.0
    elevation_mask_deg: 2.0
    kinds: [range, azimuth, elevation]
    range_sigma_m: 5.0
    range_bias_sigma_m: 5.0        # each station's range bias, drawn per run (the filter's prior)
    angle_sigma_mrad: 0.1
    stations:
      - {name: PPTX_PillarPoint, latitude_deg: 37.4975, longitude_deg: -122.4994, altitude_m: 60.0}
      - {name: VAFB_Vandenberg, latitude_deg: 34.6650, longitude_deg: -120.5870, altitude_m: 150.0}
      - {name: EAFB_Edwards, latitude_deg: 34.9600, longitude_deg: -117.9100, altitude_m: 700.0}
