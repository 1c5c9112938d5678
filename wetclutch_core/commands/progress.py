"""The progress display of the commands: :mod:`wetclutch_core.progress` (below the commands
and the studies, which both use it); re-exported here for the commands' imports."""

from wetclutch_core.progress import LineProgress, progress_bar

__all__ = ["LineProgress", "progress_bar"]
