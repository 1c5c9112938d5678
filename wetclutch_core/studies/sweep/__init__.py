"""Sweeps over operating conditions and parameters: :mod:`.design` builds the points,
:mod:`.engine` evaluates them (local worker processes), :mod:`.dask_backend` on a Dask
cluster, :mod:`.store` journals results (CSV / Parquet), :mod:`.plots` draws them and
:mod:`.run` is the ``wetclutch sweep`` command and :func:`~.run.run_sweep`."""
