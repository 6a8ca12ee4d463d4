# The MPC controller (`mammobot-oc experiment ... --controller mpc`): a CasADi problem built once,
# solved every duty cycle on the identified model. Values carry their units; weights are per mm^2
# of tip error or increment (the problem is scaled to mm). See controllers/README.md.

mpc:
  model: M2                  # identified from the shipped sweep unless --model params.yaml
  horizon: 20                # duty cycles
  solver: rti                # ipopt | fatrop | sqpmethod | rti (one Gauss-Newton SQP step per cycle)
  jit: false                 # true: compile to C with gcc once per process (pays for rti/sqpmethod)
  max_iter: 30               # full solvers only
  weight_tip: 1.0            # running tip error, per mm^2
  weight_terminal: 10.0      # terminal tip error, per mm^2
  weight_insert: 0.02        # insertion increment, per mm^2
  weight_tendon: 0.2         # tendon increment, per mm^2
  slack_linear: 100.0        # alignment slack, per mm (exact penalty)
  slack_quadratic: 100.0     # alignment slack, per mm^2
  align_threshold: 6 mm      # paper III-E: catheter-only alignment beyond this lead
  early_align_beyond: 2 mm   # align one growth cycle early only while further from the target
  disturbance_gain: 0.5      # disturbance filter gain per cycle (offset-free feedback)
  disturbance_model: curvature  # curvature: an offset on the model's curvature | output: on the tip
  curvature_min_length: 10 mm   # ... estimated only from tips of a catheter at least this long
  length_source: observed    # the catheter length of the observed tip (inverse CC) | executor
  length_gain: 0.7           # weight of the observed length against the predicted one
  efficiency_gain: 0.3       # filter gain of the growth per commanded insertion (0: fixed at 1)
  deadline: 500 ms           # a later solve falls back this cycle (see fallback)
  min_move: 0.01 mm          # smaller increments are not sent
  align_waypoint_lead: 3 mm  # on a path: align toward the target from this lead on ...
  align_waypoint_short: 0.5 mm  # ... stopping this far (arc length) before the waypoint
  align_waypoint_allowance: 1.5 mm  # a waypoint nearer than that is reached first, the lead up to this past the threshold
  arrive_fraction: 0.3       # the reference's last cycle into a waypoint: at most this of the per-cycle limit
  tendon_play: 0 mm          # tendon drive's play (half-width), compensated: first value of its estimate (PHYSICS 0-0.3 mm)
  tendon_play_gain: 0.5      # its estimate from the curvature's response at each tendon reversal (0: fixed)
  tendon_phase: low
  fallback: plan             # a late/failed/rejected solve: the previous plan's next move
                             # (re-checked against the limits), else the latched switching
                             # controller | switching: the switching controller always
  plan_max_age: 5            # cycles a previous plan is followed open loop at most

mpc-sqp:                     # the same problem solved to convergence by sqpmethod + qrqp
  model: M2
  horizon: 20
  solver: sqpmethod
  deadline: 500 ms

mpc-ipopt:
  model: M2
  horizon: 20
  solver: ipopt
  deadline: 500 ms
