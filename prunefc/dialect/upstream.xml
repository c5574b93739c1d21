<?xml version="1.0"?>
<!-- Messages and enums of the MAVLink project's common.xml that the copy bundled with pymavlink
     (and so common.xml here) does not have yet. Defined exactly as upstream (same name, id, field
     types and order, so the same CRC extra; enums with the same entries): ground stations decode
     them as their own. The standard-modes messages (AVAILABLE_MODES, CURRENT_MODE,
     AVAILABLE_MODES_MONITOR) and MAV_MODE_PROPERTY are upstream's of mavlink/mavlink
     message_definitions/v1.0/common.xml; MAV_STANDARD_MODE and MAV_CMD_DO_SET_STANDARD_MODE (262)
     are already in the bundled common.xml, identical to upstream, so they are not repeated here.
     tests/prunefc/test_dialect.py checks the CRC extras against upstream's generated headers. -->
<mavlink>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="MAV_MODE_PROPERTY" bitmask="true">
      <description>Mode properties.
      </description>
      <entry value="1" name="MAV_MODE_PROPERTY_ADVANCED">
        <description>If set, this mode is an advanced mode.
          For example a rate-controlled manual mode might be advanced, whereas a position-controlled manual mode is not.
          A GCS can optionally use this flag to configure the UI for its intended users.
        </description>
      </entry>
      <entry value="2" name="MAV_MODE_PROPERTY_NOT_USER_SELECTABLE">
        <description>If set, this mode should not be added to the list of selectable modes.
          The mode might still be selected by the FC directly (for example as part of a failsafe).
        </description>
      </entry>
      <entry value="4" name="MAV_MODE_PROPERTY_AUTO_MODE">
        <description>If set, this mode is automatically controlled (it may use but does not require a manual controller).
          If unset the mode is a assumed to require user input (be a manual mode).
        </description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="300" name="PROTOCOL_VERSION">
      <description>Version and capability of the MAVLink protocol in use. Sent in answer to MAV_CMD_REQUEST_PROTOCOL_VERSION or MAV_CMD_REQUEST_MESSAGE; a ground station that gets it speaks MAVLink 2 to the vehicle.</description>
      <field type="uint16_t" name="version">Currently active MAVLink version number * 100: v1.0 is 100, v2.0 is 200.</field>
      <field type="uint16_t" name="min_version">Minimum MAVLink version supported.</field>
      <field type="uint16_t" name="max_version">Maximum MAVLink version supported (the same as version by default).</field>
      <field type="uint8_t[8]" name="spec_version_hash">The first 8 bytes (not characters printed in hex) of the git hash of the message definitions.</field>
      <field type="uint8_t[8]" name="library_version_hash">The first 8 bytes (not characters printed in hex) of the git hash of the library.</field>
    </message>
    <message id="435" name="AVAILABLE_MODES">
      <description>Information about a flight mode.

        The message can be enumerated to get information for all modes, or requested for a particular mode, using MAV_CMD_REQUEST_MESSAGE.
        Specify 0 in param2 to request that the message is emitted for all available modes or the specific index for just one mode.
        The modes must be available/settable for the current vehicle/frame type.
        Each mode should only be emitted once (even if it is both standard and custom).
        Note that the current mode should be emitted in CURRENT_MODE, and that if the mode list can change then AVAILABLE_MODES_MONITOR must be emitted on first change and subsequently streamed.
        See https://mavlink.io/en/services/standard_modes.html
      </description>
      <field type="uint8_t" name="number_modes">The total number of available modes for the current vehicle type.</field>
      <field type="uint8_t" name="mode_index">The current mode index within number_modes, indexed from 1. The index is not guaranteed to be persistent, and may change between reboots or if the set of modes change.</field>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="properties" enum="MAV_MODE_PROPERTY">Mode properties.</field>
      <field type="char[35]" name="mode_name">Name of custom mode, with null termination character. Should be omitted for standard modes.</field>
    </message>
    <message id="436" name="CURRENT_MODE">
      <description>Get the current mode.
        This should be emitted on any mode change, and broadcast at low rate (nominally 0.5 Hz).
        It may be requested using MAV_CMD_REQUEST_MESSAGE.
        See https://mavlink.io/en/services/standard_modes.html
      </description>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="intended_custom_mode" invalid="0">The custom_mode of the mode that was last commanded by the user (for example, with MAV_CMD_DO_SET_STANDARD_MODE, MAV_CMD_DO_SET_MODE or via RC). This should usually be the same as custom_mode. It will be different if the vehicle is unable to enter the intended mode, or has left that mode due to a failsafe condition. 0 indicates the intended custom mode is unknown/not supplied</field>
    </message>
    <message id="437" name="AVAILABLE_MODES_MONITOR">
      <description>A change to the sequence number indicates that the set of AVAILABLE_MODES has changed, and that the receiver should re-request all available modes.

        The message is optional, and is only needed when the set of modes can change dynamically after boot.
        It should be emitted whenever the set of modes change.
        It should be streamed at low rate (nominally 0.3 Hz).
        See https://mavlink.io/en/services/standard_modes.html
      </description>
      <field type="uint8_t" name="seq">Sequence number. The value iterates sequentially whenever AVAILABLE_MODES changes (e.g. support for a new mode is added/removed dynamically).</field>
    </message>
  </messages>
</mavlink>
