<?xml version="1.0"?>
<!-- prunefc dialect: what common.xml lacks for the deformable tree-pruning robot.
     Message ids 24400-24499 and command ids 45400-45499 lie outside every range the
     MAVLink project allocates (common 300-10000 / 0-39999, ASLUAV 8000-8999 / 40001-41999,
     uAvionix 10001-10999, ardupilotmega 11000-11999 / 42000-42999, icarous 42000-42999,
     cubepilot 50000-50099, storm32 60000-60049 ...); tests/test_dialect.py checks that no id
     clashes with pymavlink's all.xml. -->
<mavlink>
  <include>common.xml</include>
  <include>upstream.xml</include>
  <version>1</version>
  <dialect>0</dialect>
  <enums>
    <enum name="PRUNEFC_CONTROLLER">
      <description>Flight controller law selected in the firmware.</description>
      <entry value="0" name="PRUNEFC_CONTROLLER_ADRC"><description>ADRC cascade (the paper's controller).</description></entry>
      <entry value="1" name="PRUNEFC_CONTROLLER_PID"><description>Cascaded PID baseline.</description></entry>
      <entry value="2" name="PRUNEFC_CONTROLLER_LQR"><description>LQR about hover baseline.</description></entry>
    </enum>
    <enum name="PRUNEFC_KERNELS">
      <description>Arithmetic the control kernels run in.</description>
      <entry value="0" name="PRUNEFC_KERNELS_FLOAT32"><description>IEEE float32 kernels.</description></entry>
      <entry value="1" name="PRUNEFC_KERNELS_FIXED"><description>int32 Q-format fixed-point kernels.</description></entry>
    </enum>
    <enum name="PRUNEFC_DEFORM_FLAGS" bitmask="true">
      <description>State of the deformation subsystem.</description>
      <entry value="1" name="PRUNEFC_DEFORM_FLAGS_MOVING"><description>At least one arm servo has not reached its command.</description></entry>
      <entry value="2" name="PRUNEFC_DEFORM_FLAGS_REFUSED"><description>The last deform command was refused (range or conditioning).</description></entry>
      <entry value="4" name="PRUNEFC_DEFORM_FLAGS_SATURATED"><description>Rotor speeds saturated on the last control tick.</description></entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="45400" name="MAV_CMD_PRUNEFC_DEFORM" hasLocation="false" isDestination="false">
        <description>Command the telescopic length and fold angle of one arm or all arms.</description>
        <param index="1" label="Arm" minValue="0" maxValue="4" increment="1">Arm 1-4, or 0 for all arms.</param>
        <param index="2" label="Length" units="m">Telescopic length l_i; NaN leaves it unchanged.</param>
        <param index="3" label="Fold" units="deg">Fold angle delta_i; NaN leaves it unchanged.</param>
        <param index="4">Reserved (0)</param>
        <param index="5">Reserved (0)</param>
        <param index="6">Reserved (0)</param>
        <param index="7">Reserved (0)</param>
      </entry>
      <entry value="45401" name="MAV_CMD_PRUNEFC_SET_CONTROLLER" hasLocation="false" isDestination="false">
        <description>Select the control law and the kernels' arithmetic.</description>
        <param index="1" label="Controller" enum="PRUNEFC_CONTROLLER">Control law.</param>
        <param index="2" label="Kernels" minValue="-1" maxValue="1" increment="1">0 float32, 1 fixed point, -1 unchanged.</param>
        <param index="3">Reserved (0)</param>
        <param index="4">Reserved (0)</param>
        <param index="5">Reserved (0)</param>
        <param index="6">Reserved (0)</param>
        <param index="7">Reserved (0)</param>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="24400" name="PRUNEFC_DEFORM_SETPOINT">
      <description>Arm deformation setpoint from a GCS (same effect as MAV_CMD_PRUNEFC_DEFORM for several arms at once).</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint8_t" name="arm_mask" display="bitmask">Arms to change: bit 0 = arm 1 ... bit 3 = arm 4.</field>
      <field type="float[4]" name="length" units="m">Telescopic length per arm.</field>
      <field type="float[4]" name="fold" units="rad">Fold angle delta per arm.</field>
    </message>
    <message id="24401" name="PRUNEFC_DEFORM_STATUS">
      <description>Commanded and measured arm state, and the allocation's conditioning.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (HIL time in lockstep).</field>
      <field type="float[4]" name="length_cmd" units="m">Commanded telescopic length per arm.</field>
      <field type="float[4]" name="fold_cmd" units="rad">Commanded fold angle per arm.</field>
      <field type="float[4]" name="length_meas" units="m">Measured telescopic length per arm.</field>
      <field type="float[4]" name="fold_meas" units="rad">Measured fold angle per arm.</field>
      <field type="float" name="min_singular">Smallest singular value of the normalised wrench map at the measured state.</field>
      <field type="uint8_t" name="flags" enum="PRUNEFC_DEFORM_FLAGS" display="bitmask">Deformation flags.</field>
    </message>
    <message id="24402" name="PRUNEFC_ESO_STATE">
      <description>Extended state observer estimates per channel: x, y, z, roll, pitch, yaw.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (HIL time in lockstep).</field>
      <field type="float[6]" name="z1">Estimated output per channel (m, rad).</field>
      <field type="float[6]" name="z2">Estimated output rate per channel (m/s, rad/s).</field>
      <field type="float[6]" name="z3">Estimated total disturbance per channel (m/s^2, rad/s^2).</field>
      <field type="float[6]" name="u">Virtual control applied per channel (after saturation).</field>
    </message>
    <message id="24403" name="PRUNEFC_TIMING">
      <description>Execution-time statistics of one firmware task over the last report window.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (HIL time in lockstep).</field>
      <field type="uint8_t" name="task_id">Task index (0 = control).</field>
      <field type="char[16]" name="task_name">Task name.</field>
      <field type="uint32_t" name="period_us" units="us">Nominal period.</field>
      <field type="float" name="exec_min_us" units="us">Minimum execution time.</field>
      <field type="float" name="exec_p50_us" units="us">Median execution time.</field>
      <field type="float" name="exec_p99_us" units="us">99th percentile execution time.</field>
      <field type="float" name="exec_max_us" units="us">Maximum execution time.</field>
      <field type="uint32_t" name="runs">Runs since boot.</field>
      <field type="uint32_t" name="deadline_misses">Runs that finished after their deadline, since boot.</field>
      <field type="uint32_t" name="overruns">Periods skipped because the task was still running, since boot.</field>
      <field type="float" name="load" units="%">Share of the period spent in the task (mean over the window).</field>
      <extensions/>
      <field type="float" name="late_p50_us" units="us">Median release lateness (start time minus release time: the period jitter).</field>
      <field type="float" name="late_p99_us" units="us">99th percentile release lateness.</field>
      <field type="float" name="late_max_us" units="us">Largest release lateness in the window.</field>
    </message>
    <message id="24404" name="PRUNEFC_HIL_STATE">
      <description>True local state at float32 precision and the true arm state, sent by the plant with each HIL step.
        HIL_STATE_QUATERNION carries position as degE7/mm and velocity as cm/s integers; the firmware takes
        position and velocity from here so that the MAVLink path sees exactly the float32-rounded state of the
        in-process path (docs/mavlink.md).</description>
      <field type="uint64_t" name="time_usec" units="us">Plant time.</field>
      <field type="float[3]" name="position_ned" units="m">Position of the body origin, local NED.</field>
      <field type="float[3]" name="velocity_ned" units="m/s">Velocity, local NED.</field>
      <field type="float[4]" name="length" units="m">Measured telescopic length per arm.</field>
      <field type="float[4]" name="fold" units="rad">Measured fold angle per arm.</field>
    </message>
    <message id="24405" name="PRUNEFC_HIL_TRUTH">
      <description>The plant's true external disturbance wrench (for ESO comparison; never used by the controller).</description>
      <field type="uint64_t" name="time_usec" units="us">Plant time.</field>
      <field type="float[3]" name="force_ned" units="N">External force in NED (wind on rotors, drag, pruning contact).</field>
      <field type="float[3]" name="moment_body" units="N.m">External moment in the body frame (rotor wind, pruning, gravity of the CoG offset).</field>
    </message>
    <message id="24406" name="PRUNEFC_HIL_ARM_CONTROLS">
      <description>Arm servo commands sent by the firmware with each HIL_ACTUATOR_CONTROLS.</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the control tick these belong to.</field>
      <field type="float[4]" name="length" units="m">Commanded telescopic length per arm.</field>
      <field type="float[4]" name="fold" units="rad">Commanded fold angle per arm.</field>
    </message>
    <message id="24407" name="PRUNEFC_HIL_ENCODERS">
      <description>The arm servos' encoders, sent by the plant with each HIL step: quantised measured length and fold.
        With the estimated state source the firmware takes the arm state from here, not from PRUNEFC_HIL_STATE
        (which carries the truth).</description>
      <field type="uint64_t" name="time_usec" units="us">Plant time.</field>
      <field type="float[4]" name="length" units="m">Encoder reading of the telescopic length per arm.</field>
      <field type="float[4]" name="fold" units="rad">Encoder reading of the fold angle per arm.</field>
    </message>
  </messages>
</mavlink>
