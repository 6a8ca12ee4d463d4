# The perturbed bench of issue 13: the switching controller against the MPC over 20 twin samples
# with every perturbation profile on, on target positioning and the square (`mammobot-oc bench
# --config controllers/bench-perturbed.yaml --workers 2 --out DIR`; about 20 min on 2 idle cores).
# Same keys as controllers/bench.yaml (read there for what each does); relative paths are relative
# to this file. Figures of a run of these settings: controllers/README.md, "The bench".

bench:
  controllers: [switching, mpc]
  protocols: [target, square]
  samples: 20
  first_sample: 0
  seeds: [0]
  rig: sim
  targets: ../datasets/targets/fig6_targets.csv     # the paper's Fig. 6 targets, each from retracted
  protocols_file: bench-perturbed-protocols.yaml    # the square with 10 mm steps
  perturbations: perturbations.yaml                 # the shipped profiles (controllers/perturbations.yaml)
  realtime_deadline: false
