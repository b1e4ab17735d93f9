import os

# Keep numba's cache inside the work tree so repeated test runs start fast.
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))
