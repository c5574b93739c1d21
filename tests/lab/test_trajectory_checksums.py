"""Every scenario flies the trajectory it flew before the code was reorganised, to the bit.

``tests/data/trajectory_checksums.json`` holds a SHA-256 of each scenario's in-process
run (``--quick`` duration) per controller and kernel build, recorded on a commit known to be
right and recorded again only by a change meant to change trajectories (its commit says
why: the latest, the in-process run becoming the MAVLink run's twin and the baselines
flying as C kernels). A refactor that changes any state, command, estimate or flag of any
tick changes the hash. The hashes are of this
platform's build (the C is compiled with ``-ffp-contract=off``, but libm and numpy's
SIMD paths may differ elsewhere); on another platform record them again first, from a
commit known to be right, with ``PRUNEFC_RECORD_CHECKSUMS=1``.

ADRC float32 runs in the default set; the fixed-point build and the baselines under ``-m slow``.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

pytest.importorskip("cext._kernels", reason="cext not built (make setup)")

from lab.runner import run_scenario  # noqa: E402
from prunefc.scenario import list_scenarios  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data" / "trajectory_checksums.json"
FIELDS = ("time", "position", "velocity", "euler", "rotor_speed", "rotor_cmd", "arm_lengths", "fold_angles",
          "arm_length_cmd", "fold_cmd", "eso_z3", "dist_force", "dist_moment", "setpoint", "att_ref", "mode", "flags")
RECORDED = json.loads(DATA.read_text())
CONFIGS = [("adrc", "float32"), pytest.param("adrc", "fixed", marks=pytest.mark.slow),
           pytest.param("pid", "float32", marks=pytest.mark.slow), pytest.param("lqr", "float32", marks=pytest.mark.slow)]


def trajectory_digest(traj) -> str:
    """SHA-256 over every recorded field's name, dtype and bytes."""
    import numpy as np
    h = hashlib.sha256()
    for name in FIELDS:
        a = np.ascontiguousarray(getattr(traj, name))
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _record(key: str, digest: str) -> None:
    """Write one checksum into the file; xdist workers record side by side, so read, update and write
    under a lock (each worker's copy loaded at import would drop the others' entries)."""
    import fcntl
    import tempfile
    with open(Path(tempfile.gettempdir()) / "prunefc-trajectory-checksums.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        current = json.loads(DATA.read_text())
        current[key] = digest
        DATA.write_text(json.dumps(current, indent=1, sort_keys=True) + "\n")


def test_every_scenario_file_has_recorded_checksums():
    # a mission scenario has no in-process trajectory (its vehicle logic is in the firmware process)
    names = set(list_scenarios(include_missions=False))
    assert names and {k.split("/")[0] for k in RECORDED} == names


@pytest.mark.parametrize("controller,kernels", CONFIGS)
@pytest.mark.parametrize("scenario", sorted(list_scenarios(include_missions=False)))
def test_in_process_trajectory_is_bit_identical_to_the_recorded_one(scenario, controller, kernels):
    key = f"{scenario}/{controller}/{kernels}"
    digest = trajectory_digest(run_scenario(scenario, controller=controller, kernels=kernels, quick=True).trajectory)
    if os.environ.get("PRUNEFC_RECORD_CHECKSUMS") == "1":
        _record(key, digest)
        pytest.skip("recorded")
    assert digest == RECORDED[key]
