schema: mammobot-oc/curvature/1
name: curvature_sweep
description: 'Synthetic curvature sweep from the mammobot-oc digital twin (Fig. 5
  equivalent): lengths 20-100 mm, tendon 0-5 mm up and down, 105/135 kPa abs.'
columns:
  length_mm:
    unit: mm
    description: everted (catheter) length l
  tendon_disp_mm:
    unit: mm
    description: tendon displacement at the drive, l - l_t0
  pressure_kpa_gauge:
    unit: kPa
    description: sheath gauge pressure P
  curvature_per_m:
    unit: 1/m
    description: measured curvature (CC inverse of the measured tip)
  delta_s_mm:
    unit: mm
    description: sheath-catheter misalignment (catheter minus sheath length)
  tip_x_mm:
    unit: mm
    description: measured tip, lateral (robot frame)
  tip_y_mm:
    unit: mm
    description: measured tip, along insertion (robot frame)
  tip_z_mm:
    unit: mm
    description: measured tip, out of the bending plane (robot frame)
  sweep:
    unit: '-'
    description: up (tendon pulled) or down (released)
  repeat:
    unit: '-'
    description: repetition index of a sweep
  true_curvature_per_m:
    unit: 1/m
    description: simulated ground truth (never fitted)
  true_tip_x_mm:
    unit: mm
    description: simulated ground-truth tip, lateral
  true_tip_y_mm:
    unit: mm
    description: simulated ground-truth tip, along insertion
  true_tip_z_mm:
    unit: mm
    description: ground-truth tip, out of plane (droop, tilt)
  true_length_mm:
    unit: mm
    description: ground-truth catheter length (the command minus insertion slip)
  true_fit_curvature_per_m:
    unit: 1/m
    description: curvature of the best CC fit of the twin's whole centreline
  true_tip_angle_deg:
    unit: deg
    description: ground-truth tip tangent angle in the bending plane
  true_tension_n:
    unit: N
    description: ground-truth tendon tension at the drive
robot:
  r_c: 0.6 mm
  t: 0.1 mm
  r_t: 0.125 mm
  r_s: 2.5 mm
  r_o: 0.725 mm
source:
  generator: datasets/curvature_sweep/generate.py
  command: .venv/bin/python datasets/curvature_sweep/generate.py
  seed: 1
  twin_version: '1.1'
  tip_noise_sd: 0.2 mm per axis
  twin_params:
    catheter:
      r_c: 0.6 mm
      t: 0.1 mm
      EI_proximal: 0.0025 N m^2
      EI_notched: 0.0003 N m^2
      notch_length: 40 mm
      lever_notched: 0.725 mm
      lever_proximal: 0.375 mm
      weight_per_length: 0.03 N/m
      marker_length: 3 mm
    tendon:
      r_t: 0.125 mm
      EA: 2.9 kN
      path_length: 0.5 m
      drive_compliance: 0.05 mm/N
      plateau_force: 24 N
      plateau_EA: 150 N
      plateau_smoothing: 1 N
      mu: 0.05
      backlash: 0.1 mm
    sheath:
      r_s: 2.5 mm
      EI_membrane: 0.0003 N m^2
      collapse_coefficient: 3.141592653589793
      weight_per_length: 0.19 N/m
    axial:
      p_threshold: 12 kPa
      growth_rate: 0.2 mm/(s kPa)
      growth_rate_cv: 0.0
      feed_ratio: 0.5
      tail_mu: 0.2
      insertion_compliance: 0.3 mm/N
      roller_grip: 10 N
      insert_backlash: 0.05 mm
      channel_backlash: 0.05 mm
    mount:
      gravity_x: 0.0
      gravity_y: 0.0
      gravity_z: -1.0
      base_tilt: 0.5 deg
      base_tilt_azimuth: 30 deg
      base_roll: 1 deg
    numerics:
      steps_per_segment: 16
      newton_tol_moment: 1.0e-10
      newton_tol_tension: 1.0e-08
      max_rounds: 20
    drive:
      insert_per_rad: 0.174532925199 mm/deg
      tendon_per_rad: 0.0523598775598 mm/deg
      channel_per_rad: 0.174532925199 mm/deg
protocol:
  pressures_kpa_abs:
  - 105.0
  - 135.0
  lengths_mm:
  - 20
  - 30
  - 40
  - 50
  - 60
  - 70
  - 80
  - 90
  - 100
  tendon_disp_mm:
  - 0.0
  - 0.5
  - 1.0
  - 1.5
  - 2.0
  - 2.5
  - 3.0
  - 3.5
  - 4.0
  - 4.5
  - 5.0
  repeats: 3
  step_dt_s: 0.5
  description: 'per pressure and length: reset, grow and insert at 135 kPa abs, settle
    at the measurement pressure, then sweep the tendon up and down three times through
    the drives (backlash, slip and friction memory active)'
notes: 'curvature_per_m is the CC inverse (mammobot_oc.models.cc_inverse) of the noisy
  measured catheter tip; true_curvature_per_m the same of the noise-free tip; true_fit_curvature_per_m
  the best CC fit of the whole centreline. length_mm and tendon_disp_mm are the commanded
  values a rig records. robot: r_c, t, r_t, r_s are the twin''s catheter geometry;
  r_o is its tendon lever arm in the notched section (eq. (3) would give 0.925 mm);
  the stiffness keys are left to identification.'
