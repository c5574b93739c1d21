<?xml version="1.0"?>
<!-- Messages of the MAVLink project's common.xml that the copy bundled with pymavlink (and so
     common.xml here) does not have yet. Defined exactly as upstream (same name, id, field
     types and order, so the same CRC extra): ground stations decode them as their own. -->
<mavlink>
  <version>3</version>
  <dialect>0</dialect>
  <messages>
    <message id="300" name="PROTOCOL_VERSION">
      <description>Version and capability of the MAVLink protocol in use. Sent in answer to MAV_CMD_REQUEST_PROTOCOL_VERSION or MAV_CMD_REQUEST_MESSAGE; a ground station that gets it speaks MAVLink 2 to the vehicle.</description>
      <field type="uint16_t" name="version">Currently active MAVLink version number * 100: v1.0 is 100, v2.0 is 200.</field>
      <field type="uint16_t" name="min_version">Minimum MAVLink version supported.</field>
      <field type="uint16_t" name="max_version">Maximum MAVLink version supported (the same as version by default).</field>
      <field type="uint8_t[8]" name="spec_version_hash">The first 8 bytes (not characters printed in hex) of the git hash of the message definitions.</field>
      <field type="uint8_t[8]" name="library_version_hash">The first 8 bytes (not characters printed in hex) of the git hash of the library.</field>
    </message>
  </messages>
</mavlink>
