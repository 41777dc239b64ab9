"""The live path: the monitor loop over a LiveLink, the "since seen" evidence, vehicle status
records, the live table, ``listen --replay`` and the ``listen`` / ``demo`` session."""
