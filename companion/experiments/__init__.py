"""The paper's experiments (Tables 1–7, the inverse weight problem) on an inline, process-pool or Dask executor."""
