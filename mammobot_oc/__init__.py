"""mammobot-oc: model identification and optimal control for MAMMOBOT-class steerable eversion robots.

Layers (imports point down only; see ARCHITECTURE in the repository's docs)::

    cli            thin command line
    experiments    protocols of the paper, metrics, figures
    control        switching controller, MPC, active alignment, runner
    rig            assembly from one YAML: executor + frame source + tracker
    hardware       executor protocol, Dynamixel driver, pressure regulator, bus emulator
    vision         calibration, tracking, triangulation, registration, synthetic stereo
    identification datasets in, fitted parameters with uncertainty out
    twin           physics plant (Cosserat rod, friction, growth), higher fidelity than the models
    models         pure symbolic CasADi: CC geometry, the paper's five models
    params         physical parameters in SI, YAML I/O

All values inside the library are SI (m, rad, Pa, N, s); pressures in models are gauge.
"""

__version__ = "0.1.0"
