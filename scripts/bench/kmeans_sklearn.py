"""The scikit-learn side of `you2me-bench bench kmeans`: one Lloyd fit from given seeds.

    python3 kmeans_sklearn.py DATA.npy INIT.npy MAX_ITER THREADS  -> JSON on stdout

KMeans(n_init=1, algorithm="lloyd", tol=0) from the same k-means++ seeds as the Rust side, in
float64, limited to THREADS threads (OpenMP and BLAS); only the fit is timed.
"""
import json
import sys
import time

import numpy as np
from sklearn.cluster import KMeans
from threadpoolctl import threadpool_limits

data_path, init_path, max_iter, threads = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
x = np.ascontiguousarray(np.load(data_path), dtype=np.float64)
init = np.load(init_path)
with threadpool_limits(limits=threads):
    km = KMeans(n_clusters=init.shape[0], init=init, n_init=1, algorithm="lloyd", max_iter=max_iter, tol=0.0)
    t = time.perf_counter()
    km.fit(x)
    seconds = time.perf_counter() - t
print(json.dumps({"seconds": seconds, "iterations": int(km.n_iter_), "inertia": float(km.inertia_)}))
