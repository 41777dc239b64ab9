"""Web views of the verdicts: the live page of ``listen --web`` / ``demo --web`` and the
self-contained HTML report of ``label --report`` (a layer after :mod:`mavclass.live`)."""
