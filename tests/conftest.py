import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")

try:  # two torch threads make SB3 25-50x slower on 2 cores
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover - the train extra is optional
    pass
