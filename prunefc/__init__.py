"""prunefc: a MAVLink flight-controller emulator for the deformable tree-pruning robot.

This package is the shared bottom layer: what both processes (the firmware and
the plant) and the ground station use, with no side effects and no import of
any of them: the airframe format (:mod:`prunefc.airframe`), the rotor geometry and
wrench map (:mod:`prunefc.geometry`), the mass properties (:mod:`prunefc.massprops`),
attitude conversions, the MAVLink dialect, framing and HIL codec, tlogs, scenario
files, signing, the shared conventions and the injectable wall clock. The command
line and everything that runs several parts together live in :mod:`lab`.
"""
__version__ = "0.1.0"
