"""lab: where prunefc is run, measured and compared.

The orchestration layer, the only package that imports several of the others:
the ``prunefc`` command line (:mod:`lab.cli`), the two-process stack
(:mod:`lab.up`), the demo, scenarios and their runner over either transport
(in one process, :mod:`lab.loop`; through MAVLink, :mod:`lab.runner_mavlink`),
metrics, figures, ``reproduce``, the benchmarks and the MCU harness
(:mod:`lab.mcu`). The firmware, the plant and the ground station never import it.
"""
