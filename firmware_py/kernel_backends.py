"""Kernel backends other than the host builds: what a ``kernels`` name like ``mcu:stm32f405`` means.

``FlightCore(kernels="float32" | "fixed")`` runs the C kernels compiled for the host
(cext).  A name with a colon, ``PREFIX:ARG``, asks a *backend* registered under
``PREFIX`` for objects with the same interfaces instead:

- ``controller_class()`` -> ``(kernel_module, cls)``: ``cls(params)`` behaves as
  ``cext._kernels.AdrcController`` (set_params, set_armed, set_*_target, reset, tick,
  the ``rotor_cmd``/``wrench``/``att_ref`` views, eso_state, td_state), and
  ``kernel_module`` gives the parameter layout (``paper_params``, ``PARAM_INDEX``);
- ``estimator_class()`` -> a class that behaves as ``cext._kernels.Estimator``.

The firmware imports nothing of the lab, so a backend that needs more than cext (the
processor-in-the-loop backend, ``lab.mcu.pil``: unicorn and the cross-built image)
registers itself here from above when it is imported; a name whose prefix nobody
registered raises ImportError, which FlightCore's callers already treat as "that
build is not available".
"""
from __future__ import annotations

from typing import Any, Callable, Protocol


class KernelBackend(Protocol):
    """What FlightCore asks of a backend (see the module docstring)."""

    name: str            # the full kernels name, e.g. "mcu:stm32f405"
    arithmetic: str      # "float32" or "fixed": the build it flies, FC_KERNELS's meaning

    def controller_class(self) -> tuple[Any, type]: ...

    def estimator_class(self) -> type: ...


_FACTORIES: dict[str, Callable[[str], KernelBackend]] = {}
_HINTS: dict[str, str] = {"mcu": "the processor in the loop is the lab's (lab.mcu.pil registers it): start the "
                                 "firmware as `prunefc firmware`, not `python -m firmware_py`, or import "
                                 "lab.mcu.pil before naming mcu:TARGET"}


def register(prefix: str, factory: Callable[[str], KernelBackend]) -> None:
    """Make ``PREFIX:ARG`` kernels names resolve to ``factory(ARG)`` (one backend per FlightCore)."""
    _FACTORIES[prefix] = factory


def is_backend_name(kernels: str) -> bool:
    """True for a ``PREFIX:ARG`` name (a backend's), False for the host builds' names."""
    return isinstance(kernels, str) and ":" in kernels


def resolve(kernels: str) -> KernelBackend:
    """A new backend for ``PREFIX:ARG``; ImportError when no backend is registered for PREFIX."""
    prefix, _, arg = kernels.partition(":")
    factory = _FACTORIES.get(prefix)
    if factory is None:
        hint = _HINTS.get(prefix, "no backend registered under that prefix")
        raise ImportError(f"kernels {kernels!r}: {hint}")
    return factory(arg)
