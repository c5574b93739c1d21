"""The fixed-point build by module name: ``AdrcControllerFixed`` is ``AdrcController``
with ``kernels="fixed"`` (the same Cython layer runs ``pfc_tick_q``; see docs/kernels.md).

Callers that pick the build by module (firmware_py._adrc) import this; the class can
still be switched at run time through its ``kernels`` property.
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
    paper_params,
)


class AdrcControllerFixed(AdrcController):
    """ADRC tick over the fixed-point (Q-format) kernels."""

    def __init__(self, params=None, kernels: str = "fixed"):
        super().__init__(params, kernels)


Tick = AdrcControllerFixed
