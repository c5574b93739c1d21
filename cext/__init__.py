"""cext: the control kernels in plain C99 (float32 and fixed point) with a Cython layer.

``AdrcController`` (alias ``Tick``) is one control tick over caller-owned C
structs; ``PARAM_NAMES`` lists its parameters; ``paper_params()`` is the
Table 3 preset (all from :mod:`cext._kernels`, what the firmware runs).  The
single-kernel entry points of the tests are :mod:`cext._probes`; the kernels'
float64 oracle is :mod:`lab.kernel_reference`.  See docs/kernels.md.
"""
from cext._kernels import (  # noqa: F401
    CHANNEL_FIELDS,
    CHANNELS,
    FLAG_ALLOC_REFUSE,
    FLAG_DISARMED,
    FLAG_SAT_RP,
    FLAG_SAT_THRUST,
    FLAG_SAT_YAW,
    FLAG_SATURATED,
    FLAG_TILT_LIMIT,
    MODE_ATTITUDE,
    MODE_POSITION,
    MODEL_FIELDS,
    PARAM_INDEX,
    PARAM_NAMES,
    AdrcController,
    Tick,
    paper_params,
)

__all__ = [
    "CHANNELS", "CHANNEL_FIELDS", "MODEL_FIELDS", "PARAM_NAMES", "PARAM_INDEX",
    "FLAG_SAT_YAW", "FLAG_SAT_RP", "FLAG_SAT_THRUST", "FLAG_ALLOC_REFUSE", "FLAG_TILT_LIMIT",
    "FLAG_DISARMED", "FLAG_SATURATED", "MODE_POSITION", "MODE_ATTITUDE",
    "AdrcController", "Tick", "paper_params",
]
