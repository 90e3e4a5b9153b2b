"""Co-simulation master, monolithic reference, evaluation and command line of mbej-cosim."""
import os as _os

# The hot loops multiply small matrices (tens to hundreds of rows): BLAS threads never pay there
# and fight over the two cores with a process pool.  Only effective before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
