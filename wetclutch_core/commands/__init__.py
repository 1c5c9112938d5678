"""The ``wetclutch`` commands that are not studies: ``simulate`` and ``params``, and the
argument helpers every command shares (:mod:`.args`)."""
