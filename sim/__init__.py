"""Simulated rig: the nonlinear electrohydraulic actuator (C core via cffi) and its instruments."""

import os as _os

# One BLAS thread per process: the design pipeline parallelises over processes, and threaded BLAS
# reductions change the last bits of SLICOT's results (same seed must give the same suite).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
