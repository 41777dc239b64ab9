"""One conversion of results to plain JSON: pandas / numpy values to Python types, NaN and missing as null.

``json.dumps(..., allow_nan=False)`` then never meets a NaN: JSON has none, and
readers in other languages reject the ``NaN`` token Python would write.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd


def to_jsonable(value: Any) -> Any:
    """``value`` with DataFrames (by index), dicts, lists, tuples and arrays converted throughout;
    numpy scalars as Python ones; NaN, infinities, None and pandas' NA as None."""
    if value is None or value is pd.NA:
        return None
    if isinstance(value, pd.DataFrame):
        return {str(k): to_jsonable(v) for k, v in value.to_dict(orient="index").items()}
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(float(value)) else None
    return value
