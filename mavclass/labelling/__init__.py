"""Logs -> labelled vehicles: one log (``one_log``), many logs (``fleet``), the report and the
``--truth`` scores."""
