"""Studies: the full self-supervised experiment over a series of traverses, run locally or on Dask."""
