# Switching controllers of the paper (II-F, III-E) and the open-loop controllers of Fig. 6.
# One section per controller name (`mammobot-oc experiment ... --controller NAME`); values carry
# their units. See controllers/README.md for what each setting does and why it has its value.

switching:                 # the default: the paper's law with the proportional stage latched
  variant: latched
  model: M2                # identified from the shipped sweep unless --model params.yaml
  epsilon_l: 5 mm          # paper III-E
  epsilon_t0: 0.5 mm       # paper III-E
  k_p: 0.14                # paper III-E, eq. (18): m of actuator per m of tip error
  align_threshold: 6 mm    # paper III-E
  deadband: 0.0 mm
  tendon_phase: low
  blind_growth: 10 mm      # unseen tip at the retracted start: grow while shorter than this
  carry_offset: true       # along a path, keep the tendon correction of the previous target

switching-paper:           # exactly as printed: the three modes re-tested every cycle
  variant: paper
  model: M2
  epsilon_l: 5 mm
  epsilon_t0: 0.5 mm
  k_p: 0.14
  align_threshold: 6 mm
  deadband: 0.0 mm
  tendon_phase: low
  blind_growth: 10 mm

open-loop-mechanics:       # Fig. 6: mechanics-model controller without the proportional stage
  variant: open-loop
  model: M2
  epsilon_l: 0.3 mm        # iterate the model's inverse to sub-cycle precision, then settle
  epsilon_t0: 0.02 mm
  align_threshold: 6 mm
  tendon_phase: low

open-loop-kinematics:      # Fig. 6: kinematics-model controller (K2) without the P stage
  variant: open-loop
  model: K2
  epsilon_l: 0.3 mm
  epsilon_t0: 0.02 mm
  align_threshold: 6 mm
  tendon_phase: low
