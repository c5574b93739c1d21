"""Mass properties of the deformable robot as functions of the arm state (eqs. 6-10).

Shared by the plant (its truth) and the firmware (its model), side-effect free.

The parts summed here and the back-solved fuselage inertia are
:func:`prunefc.airframe.arm_parts` and :func:`prunefc.airframe.body_inertia`
(with the reconciliations with the paper written next to them, docs/model.md):
loading an airframe already checks that fuselage inertia, so they live with
the airframe and this module imports them.  ``body_inertia`` is importable
from here too, where docs/api.md documents it.
"""
from __future__ import annotations

import numpy as np

from .airframe import Airframe, arm_parts, body_inertia, inertia_about

__all__ = ["body_inertia", "mass_properties"]


def mass_properties(af: Airframe, arm_lengths_m, fold_angles_rad) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass (kg), CoG offset ``r_CoG`` (m, body frame, eq. 6) and inertia about the CoG (kg m^2, eq. 10)."""
    lengths = np.asarray(arm_lengths_m, dtype=float).reshape(4)
    folds = np.asarray(fold_angles_rad, dtype=float).reshape(4)
    parts = arm_parts(af, lengths, folds)
    body_cog = np.asarray(af.body_cog, dtype=float)
    parts.append((af.body_mass, body_cog, body_inertia(af)))
    m_total = sum(m for m, _, _ in parts)
    cog = sum(m * r for m, r, _ in parts) / m_total
    return float(m_total), cog, inertia_about(cog, parts)
