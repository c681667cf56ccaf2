# theodolite_comp parameters: one file for the three nodes and the command line
# (`theodolite-comp ... --config config/theodolite_comp.yaml`, or
# `--ros-args --params-file config/theodolite_comp.yaml` for the nodes).
#
# Units: metres, degrees for geodetic positions, radians for angles on the wire,
# arcseconds (″) where a key says so. Frames (METHOD.md §1): deck x to the bow,
# y up (deck normal), z to starboard; station x north, y up, z east.
#
# Keys under /** are shared by every node; each node's own keys are under
# /**/<node name>, which matches the node in any namespace (-r __ns:=/ship2).
# The first block is fixed by CONTRACT.md: programs outside this package read
# it too.
/**:
  ros__parameters:
    # --- station and GPS antennas (CONTRACT) --------------------------------
    # Position of the theodolite's axis intersection T as seen from each GPS
    # antenna (lever_arm_gps1 from antenna 1, lever_arm_gps2 from antenna 2),
    # in the deck frame [x bow, y up, z starboard], metres, surveyed
    # (e.g. by laser ranging) with the ship in dock. Change when an antenna or
    # the theodolite is moved.
    lever_arm_gps1: [12.0, 4.0, -1.5]
    lever_arm_gps2: [-18.0, 4.5, 2.0]

    # --- cooperative targets (CONTRACT) --------------------------------------
    # Surveyed markers and GPS targets whose true direction from T is known.
    # Parallel arrays (ROS 2 parameters hold no lists of records): entry k of
    # each list (target_ids, target_latitudes in [-90, 90], target_longitudes
    # in [-180, 180], target_heights) describes target k. Ids must be unique
    # and match TheodoliteAngles.target_id.
    target_ids: ["M1", "M2", "G1"]
    target_latitudes: [30.12, 29.95, 29.90]      # deg, WGS-84
    target_longitudes: [122.05, 122.10, 121.98]  # deg, WGS-84
    target_heights: [35.0, 12.0, 8.0]            # m, above the WGS-84 ellipsoid

    # --- regression database (CONTRACT) --------------------------------------
    # SQLite file (embedded default; relative paths are relative to the working
    # directory) or a shared PostgreSQL server:
    #   postgresql+psycopg://user:password@host:5432/dbname
    database_url: "sqlite:///regression.db"

    # --- method thresholds (METHOD.md §4-7) -----------------------------------
    # Selection threshold of the segmented regression (Eq. 8): a sample joins
    # the ErrP segment when |dAR| <= epsilon_roll, etc. (epsilon_pitch on |dAP|,
    # |dEP|); each in (0, 1). 0.02 keeps the leak of a 24″ error below 0.5″.
    # Raise it only when a segment stays empty.
    epsilon_roll: 0.02
    epsilon_pitch: 0.02
    # Fewest samples a segment of Eq. 8 needs to give its parameter.
    min_segment_samples: 20
    # ErrH estimator of Eq. 7: "mean" (signed least-squares offset, default)
    # or "rms" (the paper's literal std/RMS reading, sign lost).
    heading_estimator: "mean"
    # Atmospheric refraction coefficient k for near-horizon targets (0 = off;
    # 0.13 is the standard atmosphere, about 30″ at 15 km).
    refraction_coefficient: 0.0
    # Pre-mission check (METHOD.md §7b): regression and extrapolation agree
    # when every axis differs by at most this much, arcseconds.
    agreement_tolerance_arcsec: 6.0
    # How a calibration is computed (METHOD.md §4): "auto" (default) uses the
    # paper's segmented regression when the targets fill all four Eq. 8
    # segments, one-sided Eq. 9 when a parameter has one segment, and a joint
    # robust fit of ErrR, ErrP, ErrH when it has none; "segmented" insists on
    # the paper's method (refused unless every segment is filled); "joint"
    # always fits jointly. Set "segmented" only to reproduce the paper.
    estimator: "auto"
    # A calibration is refused when an attitude error's standard error exceeds
    # this, arcseconds (the refusal names the parameter and the headings or
    # target sectors that would determine it). Raise it to accept weaker
    # geometry; the compensated angles' stddev then says what that costs.
    max_estimate_sigma_arcsec: 3.0
    # Residuals closer in time than this may be correlated (the periodic error
    # of a swing, the settling), seconds: the standard errors treat windows of
    # this length as the independent units. Keep it at a few swing periods.
    error_block_s: 30.0
    # Random errors (1σ) for the compensated angles' uncertainty
    # (CompensatedAngles.azimuth_stddev, elevation_stddev): one theodolite
    # reading (theodolite_noise_arcsec), arcseconds, and one attitude sample
    # [roll, pitch, heading] (attitude_noise_arcsec), arcseconds; each in
    # [0, 3600]. Take them from the instruments' specifications.
    theodolite_noise_arcsec: 2.0
    attitude_noise_arcsec: [1.0, 1.0, 2.0]
    # Clock offset between the attitude system and the theodolite (METHOD.md
    # §9), seconds: attitude stamp minus measurement epoch; compensation uses
    # the attitude at t + offset. At 6°/s of roll rate 1 ms is 22″.
    # time_offset_s: a known offset, applied before anything else (0 = none).
    # estimate_time_offset: estimate it (the remainder after time_offset_s)
    #   with the attitude errors, from the ship's motion; with too little
    #   motion it is reported as not determined and not applied.
    # max_time_offset_s: an offset beyond this is a clock fault: the
    #   calibration is refused with that reason.
    # max_time_offset_sigma_s: an estimate less precise than this is not
    #   applied (0.2 ms: where the motion determines the offset so weakly, the
    #   offset itself moves the angles by less than the noise).
    time_offset_s: 0.0
    estimate_time_offset: true
    max_time_offset_s: 0.05
    max_time_offset_sigma_s: 0.0002
    # Attitude errors that follow the motion (docs/method.md, "Attitude errors
    # that follow the motion"): besides the constants, a calibration keeps
    # terms in the instantaneous roll, pitch, their rates and accelerations,
    # only where they predict held-out data better (cross-validated by time
    # blocks), are determined and significant; else the constant model.
    # motion_terms: "auto" (18 candidates), "none", or the candidates, e.g.
    #   "roll:roll_accel, pitch:pitch_accel, heading:roll".
    # motion_min_gain: least fall of the held-out RMS for a term (0.01 = 1 %).
    # motion_max_terms: most terms kept.
    motion_terms: "auto"
    motion_min_gain: 0.01
    motion_max_terms: 6

    # The motion part measured in the mission itself (docs/method.md, "The motion
    # part, measured in the mission"; METHOD.md §10). A calibration's motion terms
    # carry into a mission only when the error is a function of the measured
    # motion; an error at the wave frequency whose phase to the roll changes with
    # the wave encounter (hull flexure) fits the same terms and is wrong in the
    # mission. The direction to a tracked object is smooth over a few wave
    # periods and the ship's motion is not, so whatever in the compensated angles
    # follows the motion, once a smooth trend (and the station's own heave, from
    # the GPS) is removed, is attitude error. The calibration's terms are the
    # prior: a term moves only where the mission's data say so (by
    # in_mission_significance σ); with too little motion, no tracked object or
    # no station position the calibration's terms are kept, and said so. The
    # constants and the clock offset stay the calibration's (a trend absorbs a
    # constant). Needs the station's position (the GPS fixes offline, ship_state
    # live).
    # in_mission: true (default) or false (the calibration's terms as they are).
    # in_mission_terms: "auto" (the calibration's terms and the swing and rate of
    #   roll and pitch on every axis) or a list, e.g. "heading:roll, heading:roll_rate".
    # in_mission_window_s: trend window, s (several wave periods; default 20).
    #   Shorter follows the object's track better, longer keeps more of the motion.
    # in_mission_forgetting_s: forgetting time of the live estimate, s (default
    #   180): how fast it follows a change (a turn, a new encounter angle).
    # in_mission_prior_arcsec: how far a term may move from the calibration's, ″
    #   of error at a working motion (5° of roll, 2° of pitch, 3°/s ...; default 10).
    # in_mission_significance: least fall of χ² in σ for a term to be moved
    #   (default 4): lower moves terms on weaker evidence.
    in_mission: true
    in_mission_terms: "auto"
    in_mission_window_s: 20.0
    in_mission_forgetting_s: 180.0
    in_mission_prior_arcsec: 10.0
    in_mission_significance: 4.0

# --- fusion node: attitude + two GPS antennas → ship_state ------------------
/**/fusion_node:
  ros__parameters:
    # Attitude input: "attitude" (theodolite_comp_msgs/ShipAttitude, the ship's
    # own convention) or "imu" (sensor_msgs/Imu, REP-103 orientation of the
    # INS's FLU body in ENU). Default "attitude".
    attitude_source: "attitude"
    # Attitude older than this (s) marks ship_state invalid; an invalid state
    # is then published every attitude_timeout. Default 0.5. Raise only for a
    # slow INS (it must stay above the INS period).
    attitude_timeout: 0.5
    # An antenna silent longer than this (s) is out of use: one-antenna mode.
    # Default 1.0 (10 fixes at 10 Hz).
    gps_timeout: 1.0
    # Process noise of T's constant-velocity Kalman filter: the ship's
    # acceleration, m/s². Default 0.5; raise for a small fast craft.
    acceleration_sigma: 0.5
    # Per-axis sigma (m) for fixes whose NavSatFix covariance is unknown.
    # Default 0.05 (differential GPS).
    default_fix_sigma: 0.05
    # Attitude history kept to interpolate to each GPS fix's epoch, s. Default 10.
    attitude_buffer_s: 10.0
    # frame_id of ship_state. Default "station".
    station_frame_id: "station"

# --- calibration node: the pre-mission procedure (METHOD.md §7) ------------
/**/calibration_node:
  ros__parameters:
    # Attitude input, as for the fusion node. Default "attitude".
    attitude_source: "attitude"
    # Settling time of the attitude system after power-on before observing, s.
    # Default 1800 (the paper observed 30 min after power-on). A
    # calibration/start request overrides it with its own warm_up_s >= 0
    # (0 = no warm-up: observe at once); NaN or negative keeps this value.
    warm_up_s: 1800.0
    # ROS time (s since the epoch) the attitude system was powered on;
    # 0 = when the calibration node started. Default 0.
    power_on_stamp: 0.0
    # Observation window of one attempt, s. Default 600. Overridable per request.
    observation_s: 600.0
    # Target observations an attempt needs before its regression. Default 200.
    min_samples: 200
    # Wait between a failed attempt and the next, s. Default 600.
    retry_delay_s: 600.0
    # Attempts before blending the last observation with the extrapolation
    # (Eq. 15, 0.8·fj + 0.2·wt). Default 3. Overridable per request.
    max_attempts: 3
    # true: an attempt that cannot be checked against the Eq. 14
    # extrapolation (fewer than 3 distinct Ks stored) fails; false (default):
    # it is accepted unchecked and the message says so.
    require_extrapolation: false
    # ROS time (s) of the mission start: the procedure finalizes by then
    # (blend or extrapolation). 0 = no deadline. Default 0.
    mission_start_stamp: 0.0
    # Database campaign the records are stored under. Default "pre_mission".
    campaign: "pre_mission"
    # Database run of the records; "" (default): the calibration id.
    run: ""
    # Ship id stored with each record's conditions (for similarity search).
    ship_id: ""
    # Theodolite id stored with each record's conditions.
    device_id: ""
    # Period of the procedure's clock ticks, s. Default 1.0.
    tick_period_s: 1.0

# --- compensation node: theodolite/angles → theodolite/compensated ----------
/**/compensation_node:
  ros__parameters:
    # "linearized" (Eq. 6 and 16, default) or "exact" (station angles
    # recomputed with the corrected attitude). They agree to < 0.1″ below 70°
    # of elevation; use "exact" for targets near the zenith.
    method: "linearized"
    # Longest wait (s, wall clock) for an attitude sample newer than a
    # measurement before answering it anyway (INVALID if not covered).
    # Default 1.0: an attitude that is only late (on a busy machine the fusion
    # node's ship_state was seen up to 0.5 s late) is waited for; one that is
    # missing costs each measurement this much before its INVALID answer.
    # It must exceed the attitude period.
    max_wait_s: 1.0
    # Answer a measurement that is newer than the latest attitude sample at
    # once, with the attitude extrapolated linearly from its last two samples
    # up to this far past the latest one (s), instead of waiting for the
    # sample after it. 0 (default) = always interpolate (wait). At 200 Hz
    # attitude 0.01 answers almost every measurement at once; the error the
    # extrapolation adds is estimated per measurement from the recent motion
    # (docs/method.md, "Extrapolated attitude": 0.2″ of roll at 10 ms in the
    # simulator's sea state 5, about 1″ for 10° of roll at an 8 s period) and
    # reported on /diagnostics.
    max_extrapolation_s: 0.0
    # The attitude rates and accelerations that motion terms in them (the
    # calibration's or the in-mission estimate's) take: "causal" (default), a
    # one-sided cubic fit over the 0.5 s of attitude up to the sample after the
    # measurement, so the waiting mode answers once that sample is there; or
    # "centred", the symmetric fit `compensate` uses by default, which waits
    # 0.3 s of attitude after each measurement. They differ by up to 1 % of
    # the rate and 12 % of the acceleration RMS (recorded motion: 2 %, 25 %),
    # the answers by at most 0.2″ RMS under terms in rates and accelerations
    # (docs/method.md, "Rates at the measurement"); `compensate --rate-filter
    # causal` gives the node's answers.
    rate_filter: "causal"
    # Longest attitude gap (s) interpolated across; measurements in a longer
    # gap are INVALID. Default 0.2. At 6°/s of roll rate 1 ms is 22″.
    max_attitude_gap: 0.2
    # Attitude history kept, s. Default 10.
    attitude_buffer_s: 10.0
    # Required frame_id of theodolite/angles ("" accepts any); other frames
    # are answered INVALID. Default "deck".
    deck_frame_id: "deck"
    # frame_id of theodolite/compensated. Default "station".
    station_frame_id: "station"
    # History depth of the best-effort theodolite input (and the output
    # queue). Default 5000: 5 s at 1 kHz, for a node held up on a busy machine.
    input_queue_depth: 5000
    # At start-up, use the database's result in force until calibration/result
    # brings one (true, default); false waits for calibration/result.
    load_calibration_from_database: true
    # The in-mission motion terms (in_mission, above) are stored in the database
    # as an "in_mission" record (its conditions: Ks, heading, speed) every this
    # many seconds, when the calibration in force changes, and at shutdown.
    # Default 3600; 0 = only on a change and at shutdown.
    mission_record_interval_s: 3600.0
    # Store those in-mission terms at all (true, default) or not (false).
    store_mission_terms: true
