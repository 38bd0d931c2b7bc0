# Robot profile: the iRobot Roomba 521 of the source paper (docs/paper.md) and
# the iRobot Open Interface figures (docs/oi.md). Every constant odometry, the
# simulator, the localizer and the line-following controller read comes from a
# profile like this one; a user profile overrides any subset of these keys.
version: 1
name: roomba521

odometry:
  wheel_base_mm: 235.0            # distance between the wheels (OI spec)
  wheel_diameter_mm: 72.0         # OI spec
  counts_per_rev: 508.8           # encoder counts per wheel revolution (OI spec)
  distance_per_count_mm: 0.444565 # pi * 72.0 / 508.8
  sample_period_s: 0.015          # sensor packets update every 15 ms

controller:
  line_threshold: 1900            # bottom IR reading: border between line and floor (paper Sec. 2)
  sensor_fault_below: 200         # a reading below this is a sensor fault (paper Sec. 2)
  follow_speed_mm_s: 200.0        # cruise speed along a line
  correction_dv_mm_s: 40.0        # paper's dv: the wheel on the line side slows, the other speeds up
  turn_speed_mm_s: 100.0          # wheel speed of a spot turn at a crossroad
  max_speed_mm_s: 500.0           # OI limit for Drive Direct
  crossroad_holdoff_s: 1.0        # crossroad detection disabled this long after an action
  crossroad_holdoff_m: 0.15       # ... and until this far from the crossroad just left
  crossroad_approach_m: 0.115     # drive on this far after a side sensor sees a crossing line: over the crossroad
  turn_gate_deg: 45.0             # a left/right turn ignores lines this far (the straight-on arm); back: 180 - this
  corner_gate_deg: 20.0           # the same for a corner of the tape (no straight-on arm to skip)
  turn_limit_deg: 400.0           # a turn that has found no line after this much rotation: line lost
  line_lost_m: 0.6                # no front sensor saw the line this far: start the bounded search
  search_deg: 35.0                # the search spins up to this far to each side, then gives up
  obstacle_clear_s: 0.5           # an obstacle counts as gone after this long unseen

localization:
  resample_points: 50             # paper Sec. 4
  scale_min: 0.95                 # bounded scale of the shape alignment
  scale_max: 1.05
  tau_m: 0.030                    # likelihood temperature, fitted by benchmarks/bench_localize_fit.py
  gate_m: 3.50                    # likelihood floor (99th percentile of true-match J), same fit
  kidnap_p: 0.02                  # probability of being somewhere unexpected, mixed into each prediction
  lost_entropy_fraction: 0.7      # lost when belief entropy exceeds this fraction of log(N)
  turn_spread_deg: 12.0           # spread of a measured crossroad rotation about the map's (turn evidence)
  turn_floor: 0.05                # share of measured rotations that say nothing (a bump, a slip): uniform

link:
  frame_timeout_s: 2.0            # no valid stream frame this long (silence or garbage): stop, link error

marks:
  stripe_m: 0.02                  # each stripe along the line: ~7 frames under a front sensor at 0.2 m/s
  gap_m: 0.03                     # floor between stripes: ~10 frames, wider than the sensor spot
  offset_m: 0.20                  # crossroad centre to the nearest stripe: clear of the crossing line
  across_m: 0.16                  # across the line: front sensors (+-0.035 m) covered 3.5 cm off centre, side ones (+-0.13 m) 4 cm clear
  max_stripes: 4                  # a mark of 4 stripes is 0.37 m before the crossroad
  miss_p: 0.02                    # a mark not seen (read 0)
  miscount_p: 0.02                # one stripe more or fewer
  false_p: 0.002                  # a 1 read where there is no mark
