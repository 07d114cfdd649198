import os

# One thread per test process: the same setting as a run, and no oversubscription on 2 cores.
os.environ.setdefault("OMP_NUM_THREADS", "1")
