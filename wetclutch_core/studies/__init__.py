"""Studies built on the kernel: calibration, reproduction of the paper, its validation report,
sweeps (design, engine, stores, Dask backend, plots) and Sobol sensitivity.

The kernel (``wetclutch_core`` top level and ``physics``) never imports from here.
"""
