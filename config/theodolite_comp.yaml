# theodolite_comp parameters: one file for the three nodes and the command line
# (`theodolite-comp ... --config config/theodolite_comp.yaml`, or
# `--ros-args --params-file config/theodolite_comp.yaml` for the nodes).
#
# Units: metres, degrees for geodetic positions, radians for angles on the wire,
# arcseconds (″) where a key says so. Frames (METHOD.md §1): deck x to the bow,
# y up (deck normal), z to starboard; station x north, y up, z east.
#
# Keys under /** are shared by every node. The first block is fixed by
# CONTRACT.md: programs outside this package read it too.
/**:
  ros__parameters:
    # --- station and GPS antennas (CONTRACT) --------------------------------
    # Position of the theodolite's axis intersection T as seen from each GPS
    # antenna, in the deck frame [x bow, y up, z starboard], metres, surveyed
    # (e.g. by laser ranging) with the ship in dock. Change when an antenna or
    # the theodolite is moved.
    lever_arm_gps1: [12.0, 4.0, -1.5]
    lever_arm_gps2: [-18.0, 4.5, 2.0]

    # --- cooperative targets (CONTRACT) --------------------------------------
    # Surveyed markers and GPS targets whose true direction from T is known.
    # Parallel arrays (ROS 2 parameters hold no lists of records): entry k of
    # each list describes target k. Ids must match TheodoliteAngles.target_id.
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
    # the ErrP segment when |dAR| <= epsilon_roll, etc. 0.02 keeps the leak of
    # a 24″ error below 0.5″. Raise it only when a segment stays empty.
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
