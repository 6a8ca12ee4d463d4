# `mammobot-oc reproduce`: what one run of the paper's study on the simulated rig contains.
# One section per size: `default` (about 8 CPU-minutes: 4-5 minutes on 2 idle cores), `quick`
# (`--quick`, about 2 CPU-minutes), `full` (`--full`: the paper's 16 targets, every controller on the
# trajectories, a larger bench; roughly 30 CPU-minutes). `--config FILE.yaml --section NAME` runs
# your own section (same keys; an unknown key is an error). Lengths carry their unit; see
# mammobot_oc/experiments/reproduce/config.py and controllers/README.md.

default:
  grid: [2, 2]                 # targets across x along insertion, spread over the paper's 60 x 20 mm grid
  target_controllers: [switching, switching-paper, open-loop-mechanics, open-loop-kinematics, mpc]
  trajectory_controllers: [switching, mpc]
  phantom_controllers: [switching, mpc]
  square_spacing: 5 mm         # the shipped protocol's step (the paper's square)
  circle_points: 20            # the shipped protocol's steps
  phantom_spacing: 5 mm
  bench: true
  bench_samples: 2             # twin parameter draws
  bench_seeds: 1
  bench_max_targets: 2         # reference points per bench run
  bench_protocols: [target]

quick:
  grid: [1, 1]                 # one target, the grid's centre
  target_controllers: [switching, switching-paper, open-loop-mechanics, open-loop-kinematics, mpc]
  trajectory_controllers: [switching]      # the MPC on the target only
  phantom_controllers: [switching]
  square_spacing: 12.5 mm      # a coarser square (8 steps), circle (6 steps) and phantom
  circle_points: 6
  phantom_spacing: 15 mm
  bench: true
  bench_samples: 1
  bench_seeds: 1
  bench_max_targets: 1
  bench_protocols: [target]

full:
  grid: [4, 4]                 # the paper's 16 targets
  target_controllers: [switching, switching-paper, open-loop-mechanics, open-loop-kinematics, mpc]
  trajectory_controllers: [switching, switching-paper, open-loop-mechanics, open-loop-kinematics, mpc]
  phantom_controllers: [switching, mpc]
  square_spacing: 5 mm
  circle_points: 20
  phantom_spacing: 5 mm
  bench: true
  bench_samples: 8
  bench_seeds: 2
  bench_max_targets: 4
  bench_protocols: [target, square]
