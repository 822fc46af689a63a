"""Import first in a benchmark script: pins the BLAS/OpenMP pools to one thread before NumPy is
imported, so timings are single-core and comparable between runs and machines."""

from __future__ import annotations

import os

for _var in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
):
    os.environ[_var] = "1"
