"""The paper's experiments on the rig model: the Python closed loop with the reference controller
(closedloop), cam tracking to steady state (tracking), Table III on either engine (table3: the
Python loop or the generated C of sim.boards.emulator), the closed-loop validation of Tables I-II
(validate, validate_suite), the step gain margin (rig_margin) and the rig model's identification
from a measured FRF family (calibrate).

They import the plant (sim), and the boards where a case runs on the generated C; the boards
import tracking's case (TrackingCase, the eq. 21 prediction) back: one experiment, two engines.
"""
