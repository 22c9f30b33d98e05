"""Simulated rig: the nonlinear electrohydraulic actuator (C core via cffi) and its instruments."""
