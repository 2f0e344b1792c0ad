"""you2me-bench from Python: ingested sequences as numpy arrays, and scoring that is the CLI's.

    import you2me_bench as yb
    seq = yb.open("you2me-data/kinect/convo43.mcap")
    seq.wearer_person_centric.shape        # (frames, 25, 3)
    data = yb.open_dataset("you2me-data")  # the manifest's sequences, with their split
    metrics = yb.evaluate({"convo43": poses}, "you2me-data", protocol="clean")

The numbers come from the Rust crates of you2me-bench, in-process: `open` reads the MCAP with
the loader the methods use, and `evaluate` runs the runner that `you2me-bench eval --method
external` runs, so its result is that command's `metrics.json`, to the last digit.
`you2me_bench.torch` adapts a dataset to `torch.utils.data` when torch is installed.
"""

from ._native import You2MeError, __version__
from .sequence import Dataset, Sequence, open, open_dataset
from .scoring import evaluate

__all__ = [
    "Dataset",
    "Sequence",
    "You2MeError",
    "__version__",
    "evaluate",
    "open",
    "open_dataset",
]
