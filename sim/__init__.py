"""The plant side: the nonlinear electrohydraulic rig and its instruments.

Here: the rig model (rig, its C core in csrc/ loaded with cffi by native), its parameter files
(rigparams, rigs/), the operating conditions, the swept-sine analyzer and the six-amplitude
measurement, the recorder's steady-state rule (steady), the verdicts on a run, and camcheck.
The experiments on it are sim.experiments, the generated firmware run against it sim.boards,
the robustness campaigns sim.campaign.

Imports generator.core, generator.design, generator.reference and generator.codegen (the suite,
the reference controller and the generated firmware it runs against the rig); never the command
line, the reporting or the supervisor.  The plant imports none of its sub-packages (the
import-linter contract in pyproject.toml).
"""

import os as _os

# One BLAS thread per process: the design pipeline parallelises over processes, and threaded BLAS
# reductions change the last bits of SLICOT's results (same seed must give the same suite).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
