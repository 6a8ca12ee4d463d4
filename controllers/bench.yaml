# The MPC-vs-switching bench (`mammobot-oc bench`): controllers x protocols x twin samples x seeds,
# every run one experiment folder under DIR/runs/. See controllers/README.md ("The bench").
# Relative paths are relative to this file's folder. Command-line options override these values.

bench:
  controllers: [switching, mpc]   # the first is the baseline of the paired differences
  protocols: [target, square]     # target positioning (the grid or `targets`) and the square
  samples: 20                     # twin samples: sample_twin_params(k) for k = first_sample, ...
  first_sample: 0
  seeds: [0]                      # with the sample, the rig seed (noise, perturbation draws)
  rig: sim
  targets: null                   # CSV x_mm, y_mm for the target protocol; null: the 16-target grid
  max_targets: null               # only the first N reference points of each protocol (quick looks)
  perturbations: null             # twin perturbation profiles (YAML, or shipped: controllers/perturbations.yaml); null: none
  twin_params: null               # base of the draws; null: the rig's twin
  model: null                     # params.yaml of `mammobot-oc identify`; null: fit the shipped sweep
  model_name: null
  protocols_file: null            # null: the shipped protocol placement and stop rules
  controller_configs: {}          # controller name -> controller YAML; default: the shipped file
  realtime_deadline: false        # false: the MPC's wall-clock solve deadline is lifted (simulated
                                  # time; a late solve on a loaded machine would change the table)
  bootstrap: 2000                 # resamples of the paired differences' bootstrap interval
  confidence: 0.95
