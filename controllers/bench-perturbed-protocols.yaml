# Protocols of the perturbed bench (controllers/bench-perturbed.yaml): the shipped protocols
# (mammobot_oc/experiments/data/protocols.yaml) with the square's steps at 10 mm instead of 5 mm
# (10 points: the shipped 20 double the bench's cost). Everything else is the shipped file's.
# The paper's experiment protocols (IV) placed in the reachable set of the default simulated rig.
# Robot frame: y along the insertion axis, x lateral toward the side the tendon bends to. The paper
# leaves the placement and the phantom geometry open; these values are ours (see controllers/README.md).
# Every value carries its unit ({value: [...], unit: mm} gives one unit to a whole vector).

grid:                      # target positioning (IV-B): 16 targets evenly over 60 mm x 20 mm
  x: [2 mm, 22 mm]         # lateral extent (20 mm); the robot bends to +x only
  y: [30 mm, 90 mm]        # extent along insertion (60 mm)
  nx: 4
  ny: 4
  diagonal: 63.2 mm        # normalisation of Table III (the grid's diagonal)

square:                    # trajectory (IV-C): 30 mm along insertion x 20 mm lateral
  center: [12 mm, 60 mm]
  size: [20 mm, 30 mm]     # (x, y) side lengths
  spacing: 10 mm           # bench: 10 mm steps (10 points; the shipped 5 mm doubles the cost)
  diagonal: 36.1 mm

circle:                    # trajectory (IV-C): 30 mm diameter
  center: [15 mm, 60 mm]
  diameter: 30 mm
  points: 20
  diagonal: 30 mm          # the paper's ratios normalise by the diameter

phantom:                   # a 2-D duct in the spirit of Fig. 9 (a scaled mammary duct; no contact forces)
  # A Y from above: a straight trunk from the channel's exit to a bifurcation, branch A curving off
  # toward the tendon side, branch B nearly straight on. Doubled-duct scale: an 8 mm lumen for the
  # 5 mm sheath. Every point lies in the default rig's reach (tests/test_phantom_path.py checks the
  # identified M2's tendon travel for each against the rig's range).
  half_width: 4 mm         # lumen radius; the walls bound the union of the trunk's and branches' tubes
  tip_radius: 0.6 mm       # the catheter's radius: a penetration is the tip's body past a wall
  spacing: 7 mm            # reference points along each branch: above epsilon_l (5 mm), so each step
                           # opens in the model-based insertion mode at the full growth per cycle
                           # (at 5 mm every step is the proportional stage's: 542 s instead of 455 s)
  trunk_spacing: 20 mm     # along the straight trunk only its end (the robot grows it in insert mode)
  skip: 8 mm               # no reference points this close to the base (the channel's exit)
  pass_tolerance: 2 mm     # a waypoint is passed within this (the lumen leaves the tip 3.4 mm);
                           # a branch's last point converges under the stop rules below
  back_spacing: 4 mm       # on the way back: below epsilon_l, so the proportional stage retracts and
                           # relaxes the tendon together (at 7 mm the insertion mode retracted at
                           # the held tendon and the tip swept 0.25-1.2 mm into the crotch)
  between: retract         # back along A to the bifurcation, then into B (not home and regrow)
  trunk:
    x: {value: [0, 0], unit: mm}
    y: {value: [0, 20], unit: mm}
  branches:
    - name: A              # curves off toward the tendon side (about 50 deg at its end)
      x: {value: [0, 0.8, 2.6, 5.4, 8.9, 12.8], unit: mm}
      y: {value: [20, 25, 30, 34.6, 38.6, 42.0], unit: mm}
    - name: B              # nearly straight on
      x: {value: [0, 0.3, 1.1, 2.4], unit: mm}
      y: {value: [20, 30, 40, 50], unit: mm}

stop:                      # when one target step ends (mammobot_oc.control.StopRules)
  tolerance: 0.5 mm        # converged: planar tip error (vision frame) below this ...
  dwell: 3                 # ... for this many consecutive observations
  max_cycles: 300
  max_rig_s: 3600 s
  max_wall_s: 3600 s
  no_progress_cycles: 60
  progress_min: 0.05 mm
  max_saturated: 5
  max_invalid: 10
  max_sheath_catheter: 20 mm
