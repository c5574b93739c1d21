"""Test doubles and fixtures shared by the test modules (no test module imports another).

- :mod:`support.fakes`: a fake lockstep HIL plant server, a minimal UDP ground station, free ports.
- :mod:`support.rig`: the firmware in a thread against those two.
- :mod:`support.bench`: the firmware in process, states fed directly, a manual wall clock.
- :mod:`support.fuzzing`: malformed and absurd frames.
- :mod:`support.stack`: the two-process stack of ``prunefc up``.
- :mod:`support.mcu`: the MCU toolchain check and the cached cycle budgets.
"""
