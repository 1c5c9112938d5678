"""The SSP system and the co-simulation master built on the FMUs: :mod:`.ssp_package` writes
and validates the SSP 1.0 package, :mod:`.study` reads it, drives the FMUs and compares the
coupling methods (``wetclutch cosim``)."""
