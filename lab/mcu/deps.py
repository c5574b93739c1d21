"""The harness's third-party packages (the ``mcu`` extra), imported on first use.

unicorn runs the image, pyelftools reads it, capstone decodes it.  They are imported
here, lazily, so that the rest of ``lab`` imports without them and a missing one
says how to install it instead of failing with a bare ImportError.
"""
from __future__ import annotations

import importlib
from types import ModuleType

#: import name -> PyPI distribution
_DISTRIBUTIONS = {"unicorn": "unicorn", "capstone": "capstone", "elftools": "pyelftools"}


class EmulatorMissing(RuntimeError):
    """A package of the ``mcu`` extra (unicorn, capstone, pyelftools) is not installed."""


def require(module: str) -> ModuleType:
    """Import ``module`` (e.g. ``"unicorn.arm_const"``) or raise :class:`EmulatorMissing`."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        dist = _DISTRIBUTIONS.get(top, top)
        raise EmulatorMissing(f"{dist} not installed; `pip install {dist}` "
                              "(or `pip install prunefc[mcu]`)") from None
