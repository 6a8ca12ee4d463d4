# Digital-twin defaults (mammobot_oc.twin). Every value carries its unit; the comment gives its source
# (PHYSICS.md ranges, the paper, geometry, or a stated assumption). Unknown keys are errors.
catheter:
  r_c: 0.6 mm               # paper Table I
  t: 0.1 mm                 # assumption: 1.2 mm OD / 1.0 mm ID NiTi tube (Table I's 0.52 mm leaves no lumen)
  EI_proximal: 2.5e-3 N m^2 # E pi (r_c^4 - r_i^4)/4 with E = 47 GPa (PHYSICS: 2e-3..5e-3, E 40-75 GPa)
  EI_notched: 3.0e-4 N m^2  # assumption inside PHYSICS's 3e-5..6e-4 (laser-notched section)
  notch_length: 40 mm       # assumption: notched distal length
  lever_notched: 0.725 mm   # r_i - r_t = 0.375 mm plus a 0.35 mm neutral-axis shift (PHYSICS 0.65-0.8)
  lever_proximal: 0.375 mm  # r_i - r_t: plain tube, neutral axis on the centreline
  weight_per_length: 0.03 N/m   # PHYSICS: NiTi tube about 0.03 N/m
  marker_length: 3 mm       # assumption: black heat-shrink marker at the tip
tendon:
  r_t: 0.125 mm             # paper Table I
  EA: 2.9 kN                # NiTi 0.25 mm, E about 59 GPa (PHYSICS 2.0-3.7 kN)
  path_length: 0.5 m        # drive to tip anchor (PHYSICS 0.2-1.0 m)
  drive_compliance: 0.05 mm/N   # assumption: spool, mount and sleeve
  plateau_force: 24 N       # superelastic plateau onset (PHYSICS 20-29 N)
  plateau_EA: 150 N         # assumption: plateau slope about 5 % of EA
  plateau_smoothing: 1 N    # assumption: width of the smooth knee
  mu: 0.05                  # tendon-lumen friction (PHYSICS 0.05-0.3): low end, gives about 6 deg of hysteresis
  backlash: 0.1 mm          # half-width of the play on the tendon drive (PHYSICS 0-0.3 mm)
sheath:
  r_s: 2.5 mm               # paper Table I
  EI_membrane: 3.0e-4 N m^2 # membrane bending stiffness before wrinkling (PHYSICS 5e-5..1e-3)
  collapse_coefficient: 3.141592653589793   # Comer-Levy collapse moment pi P r_s^3
  weight_per_length: 0.19 N/m   # PHYSICS: saline in the sheath, in air
axial:
  p_threshold: 12 kPa       # growth threshold, gauge (PHYSICS 5-20 kPa)
  growth_rate: 0.2 mm/(s kPa)   # assumption: 4.4 mm/s at 34 kPa gauge
  growth_rate_cv: 0.0       # assumption: deterministic growth by default
  feed_ratio: 0.5           # PHYSICS: one unit of spool payout gives half a unit of growth
  tail_mu: 0.2              # assumption: tail-catheter friction (PHYSICS: drag of order mu P 2 pi r_c per m)
  insertion_compliance: 0.3 mm/N  # assumption: rollers and servo position gain
  roller_grip: 10 N         # assumption: creep of the insertion rollers (half the travel passes at this drag)
  insert_backlash: 0.05 mm  # assumption
  channel_backlash: 0.05 mm # assumption
mount:
  gravity_x: 0.0            # robot lying horizontal, bending plane horizontal, gravity along -z
  gravity_y: 0.0
  gravity_z: -1.0
  base_tilt: 0.5 deg        # PHYSICS: <= 2 deg
  base_tilt_azimuth: 30 deg # assumption: direction of the tilt about y
  base_roll: 1 deg          # PHYSICS: <= 5 deg
numerics:
  steps_per_segment: 16     # RK4 steps in each of three segments (grid-convergence test)
  newton_tol_moment: 1.0e-10    # N m
  newton_tol_tension: 1.0e-8    # N
  max_rounds: 20
drive:                      # mammobot_oc.params.DriveParams, the rig config's values (hardware/rig.yaml)
  insert_per_rad: 0.01 m/rad    # 10 mm capstan = 0.1745 mm/deg
  tendon_per_rad: 0.003 m/rad   # 3 mm spool = 0.0524 mm/deg
  channel_per_rad: 0.01 m/rad   # 10 mm capstan
