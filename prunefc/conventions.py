"""Numbers that several parts must agree on, defined once and importable without any build.

- **Kernel output flags**: the bits of ``pfc_output_t.flags`` that the C kernels set
  (``cext/include/pfc.h``, ``PFC_FLAG_*``; a test reads the header and compares) and that
  the firmware reports (``PRUNEFC_DEFORM_STATUS`` saturation, the flight core's flags).
- **Setpoint kinds** of the control core: what ``sp`` means (``PFC_MODE_*``).
- **Flight modes**: the firmware's ``HEARTBEAT.custom_mode`` values, which the ground
  station reads back (docs/mavlink.md).
"""
from __future__ import annotations

# --- kernel output flags (pfc.h PFC_FLAG_*) ------------------------------------------------------
FLAG_SAT_YAW = 0x01        # yaw moment scaled down
FLAG_SAT_RP = 0x02         # roll/pitch moments scaled down
FLAG_SAT_THRUST = 0x04     # thrust scaled / speeds clipped
FLAG_ALLOC_REFUSE = 0x08   # map ill-conditioned: last good inverse used
FLAG_TILT_LIMIT = 0x10     # eq. 30 tilt / minimum-thrust limit active
FLAG_DISARMED = 0x20
FLAG_SATURATED = FLAG_SAT_YAW | FLAG_SAT_RP | FLAG_SAT_THRUST

# --- what the control core's setpoint holds (pfc.h PFC_MODE_*) -----------------------------------
SETPOINT_POSITION = 0      # sp = [x, y, z, yaw] NED
SETPOINT_ATTITUDE = 1      # sp = [roll, pitch, yaw, thrust N]

# --- flight modes: HEARTBEAT.custom_mode -----------------------------------------------------------
MODE_IDLE = 0
MODE_TAKEOFF = 1
MODE_POSITION = 2
MODE_ATTITUDE = 3
MODE_LAND = 4
MODE_NAMES = {MODE_IDLE: "IDLE", MODE_TAKEOFF: "TAKEOFF", MODE_POSITION: "POSITION",
              MODE_ATTITUDE: "ATTITUDE", MODE_LAND: "LAND"}
