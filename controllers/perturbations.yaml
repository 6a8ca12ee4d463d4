# Perturbation profiles of the simulated rig: what the bench (controllers/bench.yaml) runs the
# controllers against. Read by mammobot_oc.rig.load_perturbations (a ParamSet: every value with its
# unit, an unknown key is an error naming this file and the key); every profile is OFF unless set,
# so deleting a section turns it off. All draws come from the rig's seed (--seed), each profile on
# its own stream: the same seed gives the same cycles.csv.
#
#   mammobot-oc experiment target --perturbations controllers/perturbations.yaml   (or: shipped)
#
# Sources: "trace" is the public trace of an earlier MAMMOBOT prototype cited in issue 13 (the sheath
# sets back 2-3.5 mm in every zig-zag; growth stalls, one 3.5 s stall in 20 s); the rest are labelled
# assumptions. Physics: mammobot_oc/twin/perturbations.py; docs/perturbations.md.

stall:                      # growth stalls (twin): a growth phase everts nothing for a while
  probability: 0.1          # trace: one stall in 20 s = ten 2 s duty cycles
  duration: [3.5 s, 3.5 s]  # trace: 3.5 s (drawn uniformly in [min, max]); spans two growth phases
  residual: 0               # assumption: no eversion while stalled; the channel's feed slips
setback:                    # sheath set-back (twin): the tip inverts back after each pressure drop
  mean: 2.75 mm             # trace: 2-3.5 mm per zig-zag ...
  spread: 0.75 mm           # ... uniform in mean +- spread
  duration: 0.5 s           # assumption: within the first half of the 1 s low-pressure phase
  max_fraction: 0.8         # assumption: the largest set-back is at most 0.8 of what the growth phase
                            # before could evert (the prototype re-everted it); a slower twin sample
                            # sets back proportionally less (the nominal twin's 4.4 mm phase: unscaled)
spread:                     # per-run spread over the twin's parameters (drawn once per run)
  friction_cv: 0.3          # assumption: log-normal factor on tendon.mu and axial.tail_mu (PHYSICS mu 0.05-0.3)
  creep_cv: 0.3             # assumption: log-normal factor on axial.roller_grip (insertion creep)
  backlash: 0.05 mm         # assumption: Gaussian change of tendon.backlash (PHYSICS 0-0.3 mm), clipped at 0
observer:                   # at the observer (truth and vision observers alike)
  noise: 0.2 mm             # assumption: Gaussian per coordinate; vision-sim's tracker scatters about this
  dropout: 0.05             # assumption: a tip is lost 5 % of the time ...
  burst: 1 s                # ... in dropouts of 1 s on average (glare, the sheath's fold); 0 s: independent
  tips: both                # both tips drop out, independently
