"""Processor in the loop: the cross-compiled kernels fly the vehicle, tick by tick, in unicorn.

``kernels="mcu:stm32f405"`` (also ``mcu:stm32h743``, and ``mcu:stm32f103``, which runs the
fixed-point build) makes :class:`firmware_py.core.FlightCore` run its estimator and its
ADRC tick inside an emulated Cortex-M instead of through cext on the host::

    import lab.mcu.pil                          # registers the "mcu" kernels prefix
    core = FlightCore(airframe, kernels="mcu:stm32f405")
    ...                                         # fly as usual: estimate(), tick()
    core.kernel_backend.stats()                 # cycles per tick on the target's clock

The images are the ones ``prunefc mcu-budget`` builds and measures (lab.mcu.build:
the controller's kernel set of the target profile and the ``estimator`` set, each
with its shim).  Inputs are written into the shim's scratch buffers, the shim's
``shim_tick`` runs, outputs are read back; the kernels' state and parameters stay
in the emulated RAM (the images' ``g_state``/``g_params``) from tick to tick.  The
host side keeps a *mirror*: a cext object of the same build whose C structs receive
the MCU's output and state words after every tick, so every view and accessor the
firmware reads (``rotor_cmd``, ``eso_state()``, ``est.pos``, ``P``...) works unchanged
and shows what the MCU computed.

Cycles: every executed block is recorded by a native unicorn block hook (C, no Python
per block, runtime/pil_count.c) and priced from a per-block cost table that is filled
the first time a block runs, from the image's decoded instructions with the same
pricing as :class:`lab.mcu.emulator.Counter` (lab.mcu.isa); only the blocks inside
the tick function (``pfc_est_step``, ``pfc_tick``/``pfc_tick_q``) count, as in
``mcu-budget``.  A firmware tick's cycles are the estimator's plus the controller's.
"""
from __future__ import annotations

from array import array
import ctypes
import functools
import os
import shutil
import subprocess
import tempfile
import weakref
from typing import Any

import numpy as np

from firmware_py import kernel_backends

from .build import (BUILD_RECIPE, COMMON_CFLAGS, RUNTIME, BuildError, CrossBuild, ToolchainMissing, _cache_root,
                    _digest, cross_build, host_build, kernel_set)
from .deps import EmulatorMissing, require
from .emulator import Counter, Machine
from .isa import stream
from .targets import Target, load_target

PREFIX = "mcu"
#: blocks one shim call may execute before the trace buffer overflows (a tick is ~500-3000)
TRACE_CAPACITY = 1 << 17
_COUNTER_SOURCE = RUNTIME / "pil_count.c"


# ---------------------------------------------------------------- the native counter
class _Trace(ctypes.Structure):
    _fields_ = [("trace", ctypes.c_void_p), ("cap", ctypes.c_uint32), ("n", ctypes.c_uint32),
                ("overflow", ctypes.c_uint32), ("pad", ctypes.c_uint32)]


class _Table(ctypes.Structure):
    _fields_ = [("slot", ctypes.c_void_p), ("rec", ctypes.c_void_p), ("nslots", ctypes.c_uint32),
                ("base", ctypes.c_uint32), ("stride", ctypes.c_uint32), ("rmax", ctypes.c_uint32),
                ("entry", ctypes.c_uint32), ("pad", ctypes.c_uint32)]


class _Call(ctypes.Structure):
    _fields_ = [("uc", ctypes.c_void_p), ("reg_write", ctypes.c_void_p), ("emu_start", ctypes.c_void_p),
                ("mem_write", ctypes.c_void_p), ("mem_read", ctypes.c_void_p),
                ("reg_r0", ctypes.c_int32), ("reg_r1", ctypes.c_int32), ("reg_sp", ctypes.c_int32),
                ("reg_lr", ctypes.c_int32), ("entry", ctypes.c_uint32), ("until", ctypes.c_uint32),
                ("stack_top", ctypes.c_uint32), ("in_addr", ctypes.c_uint32), ("out_addr", ctypes.c_uint32),
                ("state_addr", ctypes.c_uint32), ("in_bytes", ctypes.c_uint32), ("out_bytes", ctypes.c_uint32),
                ("state_bytes", ctypes.c_uint32)]


@functools.lru_cache(maxsize=1)
def counter_library() -> ctypes.CDLL:
    """runtime/pil_count.c built for the host (cached like lab.mcu.build.host_build) and loaded."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise BuildError("no host C compiler (cc/gcc) found for the PIL cycle counter")
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    cflags = list(COMMON_CFLAGS) + ["-fPIC", "-shared"]
    key = _digest([BUILD_RECIPE, version, " ".join(cflags), _COUNTER_SOURCE.read_bytes()])
    final = _cache_root() / f"host-pil-count-{key}.so"
    if not final.exists():
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".host-pil-", suffix=".so", dir=final.parent)
        os.close(fd)
        proc = subprocess.run([cc, *cflags, str(_COUNTER_SOURCE), "-o", tmp], capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"building {_COUNTER_SOURCE.name}: {proc.stderr}")
        os.replace(tmp, final)
    lib = ctypes.CDLL(str(final))
    lib.pil_on_block_address.restype = ctypes.c_void_p
    lib.pil_price.restype = ctypes.c_int64
    lib.pil_price.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    lib.pil_tick.restype = ctypes.c_int
    lib.pil_tick.argtypes = [ctypes.c_void_p] * 5
    lib.pil_tick_priced.restype = ctypes.c_int64
    lib.pil_tick_priced.argtypes = [ctypes.c_void_p] * 7
    return lib


def _unicorn_lib():
    """The ctypes handle of libunicorn the Python binding uses (its location moved in 2.1)."""
    try:
        from unicorn.unicorn_py3.unicorn import uclib   # unicorn >= 2.1
        return uclib
    except ImportError:                                  # pragma: no cover - unicorn 2.0
        from unicorn.unicorn import _uc
        return _uc


class BlockClock:
    """Counts the target cycles of one function's calls on one :class:`Machine`.

    ``start()`` before a call (``Image.run`` does it), ``cycles()`` after it.  The hook
    is native, the pricing is C over a table of per-block costs built lazily from
    :meth:`Counter.block`, so the steady state costs no Python per block; a block whose
    start address was translated with another size (a table conflict) is priced by the
    Python :meth:`Counter.profile` for that call, the reference the table reproduces.

    The C walk counts from the counted function's entry to its return; a tail call out
    of it (which the Counter's shadow stack would stop counting at) does not occur in
    the current images, and ``verify=True`` would show one as a difference."""

    def __init__(self, machine: Machine, count: str, verify: bool = False) -> None:
        self.verify = verify            # also price every call with Counter.profile and compare (tests)
        self.machine = machine
        self.counter = Counter(machine.build)
        self.count = count
        self.entry = machine.elf.symbols[count].start
        lib = counter_library()
        self._lib = lib
        self._buf = np.zeros(2 * TRACE_CAPACITY, dtype=np.uint32)
        self._trace = _Trace(self._buf.ctypes.data, TRACE_CAPACITY, 0, 0, 0)
        self._out = np.zeros(3, dtype=np.int64)      # blocks, taken branches, unicorn error
        table = machine.build.target.cycles
        # the FPU can be busy for at most one divide/square-root latency when a block starts
        self.rmax = max(int(table.get("fp_div", 0)), int(table.get("fp_sqrt", 0)), 0) + 1
        self.stride = 2 + 4 * (self.rmax + 1)
        self.base = machine.build.target.flash_origin
        top = max(self.counter.insns) + 4
        self.nslots = (top - self.base) // 2 + 1
        self._slot = np.full(self.nslots, -1, dtype=np.int32)
        self._rec = np.zeros((256, self.stride), dtype=np.int32)
        self._nrec = 0
        self._table = _Table(self._slot.ctypes.data, self._rec.ctypes.data, self.nslots, self.base, self.stride,
                             self.rmax, self.entry, 0)
        self.trace_address = ctypes.addressof(self._trace)   # pil_tick clears the trace it is given
        self.table_address = ctypes.addressof(self._table)
        self.result_address = self._out.ctypes.data
        self.fallbacks = 0              # calls priced by the Python counter (table conflicts)
        handle = ctypes.c_size_t()
        uc_mod = require("unicorn")
        status = _unicorn_lib().uc_hook_add(machine._fast._uch, ctypes.byref(handle), uc_mod.UC_HOOK_BLOCK,
                                            ctypes.c_void_p(lib.pil_on_block_address()),
                                            ctypes.c_void_p(ctypes.addressof(self._trace)),
                                            ctypes.c_uint64(1), ctypes.c_uint64(0))
        if status != 0:
            raise RuntimeError(f"uc_hook_add failed ({status})")
        self._hook = handle.value

    def remove_hook(self) -> None:
        """Stop counting (benchmarks compare the bare emulator with the counting one)."""
        if self._hook is not None:
            _unicorn_lib().uc_hook_del(self.machine._fast._uch, ctypes.c_size_t(self._hook))
            self._hook = None

    def start(self) -> None:
        """Forget the previous call's trace (:meth:`Image.run` does it for the tick)."""
        self._trace.n = 0
        self._trace.overflow = 0

    def _add_block(self, address: int, size: int) -> bool:
        """Price one block for every FPU-busy state and both branch outcomes; False on a slot conflict."""
        k = (address - self.base) >> 1
        if not 0 <= k < self.nslots or self._slot[k] >= 0:
            return False
        bc = self.counter.block(address, size)
        if self._nrec == len(self._rec):
            self._rec = np.concatenate([self._rec, np.zeros_like(self._rec)])
            self._table.rec = self._rec.ctypes.data
        row = self._rec[self._nrec]
        row[0] = size
        fall = bc.fallthrough & 0xFFFFFFFF          # -1 (no instruction) stays an impossible address
        row[1] = fall - (1 << 32) if fall >= 1 << 31 else fall
        base = 1000                      # stream() is shift-invariant: any clock will do
        for r in range(self.rmax + 1):
            for taken in (0, 1):
                now, fpu_free = stream(bc, bool(taken), base, base + r)
                rest = max(0, fpu_free - now)
                if rest > self.rmax:
                    raise RuntimeError(f"block {address:#x}: FPU busy {rest} cycles beyond the table")
                row[2 + 4 * r + 2 * taken] = now - base
                row[3 + 4 * r + 2 * taken] = rest
        self._slot[k] = self._nrec
        self._nrec += 1
        return True

    def priced(self, cycles: int) -> int:
        """``cycles`` as the C pricing found them for the last call (checked when verifying)."""
        if self.verify:
            ref = self.counter.profile(self.trace(), 0, entry="shim_tick", count=self.count).cycles
            if ref != cycles:
                raise AssertionError(f"{self.count}: table priced {cycles} cycles, Counter.profile {ref}")
        return int(cycles)

    @property
    def blocks(self) -> int:
        """Blocks counted in the last call (-1 when the Python counter priced it)."""
        return int(self._out[0])

    @property
    def taken_branches(self) -> int:
        """Taken control transfers counted in the last call."""
        return int(self._out[1])

    def trace(self) -> list[tuple[int, int]]:
        """The last call's block trace, (address, size) pairs."""
        n = self._trace.n
        return [(int(a), int(s)) for a, s in self._buf[:2 * n].reshape(-1, 2)]

    def cycles(self) -> int:
        """Cycles of the counted function in the call since :meth:`start`."""
        if self._trace.overflow:
            raise RuntimeError(f"more than {TRACE_CAPACITY} blocks in one call: raise TRACE_CAPACITY")
        price = self._lib.pil_price
        args = (self.trace_address, self.table_address, self.result_address)
        while True:
            res = price(*args)
            if res >= 0:
                return self.priced(res)
            i = -res - 1
            a, s = int(self._buf[2 * i]), int(self._buf[2 * i + 1])
            if not self._add_block(a, s):
                self.fallbacks += 1
                p = self.counter.profile(self.trace(), 0, entry="shim_tick", count=self.count)
                self._out[0], self._out[1] = -1, p.taken_branches
                return p.cycles


# ---------------------------------------------------------------- the emulated MCU
class Image:
    """One image in its machine, driven tick by tick: where its shim keeps the kernel's
    state and parameters, and :meth:`run`, one ``shim_tick`` in a single C call."""

    def __init__(self, build: CrossBuild, verify: bool) -> None:
        from .emulator import MAGIC_RETURN, SCRATCH
        m = Machine(build)
        params = m.elf.symbols.get("g_params")
        if params is None:
            raise RuntimeError(f"{build.elf}: no g_params symbol (shim not ours?)")
        self.machine = m
        self.clock = BlockClock(m, build.kset.tick, verify)
        self.state_addr, self.state_bytes = m.state_addr, m.state_bytes
        self.params_addr, self.params_bytes = params.value, params.size
        self.words_in, self.words_out = m.words_in, m.words_out
        arm = require("unicorn.arm_const")
        uc = _unicorn_lib()

        def fn(f) -> int:
            return ctypes.cast(f, ctypes.c_void_p).value
        self._call = _Call(m._fast._uch.value, fn(uc.uc_reg_write), fn(uc.uc_emu_start), fn(uc.uc_mem_write),
                           fn(uc.uc_mem_read), arm.UC_ARM_REG_R0, arm.UC_ARM_REG_R1, arm.UC_ARM_REG_SP,
                           arm.UC_ARM_REG_LR, m.elf.address("shim_tick") & ~1, MAGIC_RETURN, m.stack_top,
                           SCRATCH, SCRATCH + 0x8000, m.state_addr, 4 * m.words_in, 4 * m.words_out, m.state_bytes)
        self._call_address = ctypes.addressof(self._call)
        lib = counter_library()
        self._tick, self._tick_priced = lib.pil_tick, lib.pil_tick_priced
        c = self.clock
        self._priced_args = (self._call_address, c.trace_address, c.table_address)

    def run(self, words_in: int, words_out: int, state: int) -> None:
        """One ``shim_tick``: input words from the host address ``words_in``, output words to
        ``words_out``, the kernel's state struct to ``state`` (0: not read); the block
        trace is left in :attr:`clock` for :meth:`BlockClock.cycles`."""
        err = self._tick(self._call_address, self.clock.trace_address, words_in, words_out, state)
        if err:
            raise RuntimeError(f"{self.machine.build.elf.name}: unicorn error {err} in shim_tick")

    def tick(self, words_in: int, words_out: int, state: int) -> int:
        """:meth:`run` and the tick's cycles, in one C call once every block is in the table."""
        clock = self.clock
        res = self._tick_priced(*self._priced_args, words_in, words_out, state, clock.result_address)
        if res >= 0:
            return clock.priced(res)
        if res == -(1 << 63):
            raise RuntimeError(f"{self.machine.build.elf.name}: unicorn error {int(clock._out[2])} in shim_tick")
        return clock.cycles()        # a block seen for the first time: price it, then the trace


class Processor:
    """One emulated microcontroller flying a FlightCore: its controller and estimator images,
    and the cycles of every firmware tick (estimator + controller) on the target's clock.

    This is the ``mcu:TARGET`` kernel backend of :mod:`firmware_py.kernel_backends`:
    ``controller_class()`` and ``estimator_class()`` give FlightCore objects with the
    cext interfaces that run in this processor."""

    def __init__(self, target: str | Target, verify: bool = False) -> None:
        """``target``: a profile name (lab/targets) or a loaded profile; ``verify``: price every
        call a second time with the Python :class:`Counter` and raise on a difference (slow)."""
        self.target = load_target(target) if isinstance(target, str) else target
        self.name = f"{PREFIX}:{self.target.name}"
        self.arithmetic = self.target.kernels          # the build the profile's image runs
        try:
            self.controller_image = Image(cross_build(self.target, kernel_set(self.arithmetic)), verify)
            self.estimator_image = Image(cross_build(self.target, kernel_set("estimator")), verify)
        except (ToolchainMissing, EmulatorMissing) as exc:
            # FlightCore's callers read ImportError as "that build is not available here"
            raise ImportError(f"kernels {self.name}: {exc}") from exc
        # int64 arrays, not lists: an hour at 1 kHz is 3.6 M ticks (58 MB here, ~260 MB as Python ints)
        self._ticks = array("q")
        self._est_ticks = array("q")
        self._pending_est = 0
        self._controller: weakref.ref | None = None
        self._q_conv = _host_q_conversions() if self.arithmetic == "fixed" else None

    # -- the backend interface
    def controller_class(self):
        """(cext._kernels, factory): ``factory(params)`` is a :class:`PilController` in this processor."""
        from cext import _kernels
        return _kernels, functools.partial(PilController, self)

    def estimator_class(self):
        """A factory: ``factory(params)`` is a :class:`PilEstimator` in this processor."""
        return functools.partial(PilEstimator, self)

    # -- accounting
    @property
    def budget_cycles(self) -> int:
        """Cycles of one control period on the target's clock."""
        return self.target.budget_cycles

    def _estimator_ran(self, cycles: int) -> None:
        if self._controller is not None and self._controller() is not None:
            self._pending_est += cycles      # the controller tick that follows closes this tick
        else:
            self._ticks.append(cycles)       # a baseline controller: the estimator is the whole MCU tick
            self._est_ticks.append(cycles)

    def _controller_ran(self, cycles: int) -> None:
        self._ticks.append(cycles + self._pending_est)
        self._est_ticks.append(self._pending_est)
        self._pending_est = 0

    @property
    def cycles(self) -> np.ndarray:
        """Cycles of every firmware tick so far (estimator + controller), in order."""
        return np.frombuffer(self._ticks, dtype=np.int64).copy()

    @property
    def estimator_cycles(self) -> np.ndarray:
        """The estimator's share of each tick in :attr:`cycles` (0 on the truth state source)."""
        return np.frombuffer(self._est_ticks, dtype=np.int64).copy()

    @property
    def ticks(self) -> int:
        """Firmware ticks counted so far."""
        return len(self._ticks)

    def cycles_since(self, index: int) -> np.ndarray:
        """Cycles of the ticks from ``index`` on (what a report window needs, without copying the whole run)."""
        return np.asarray(self._ticks[index:], dtype=np.int64)

    @property
    def clock_hz(self) -> int:
        """The target's core clock."""
        return int(self.target.clock_hz)

    def clear(self) -> None:
        """Forget the recorded ticks (the kernels' state is untouched)."""
        del self._ticks[:]
        del self._est_ticks[:]
        self._pending_est = 0

    def stats(self) -> dict[str, Any]:
        """Per-tick figures so far: count, max, p99, mean, deadline misses (ticks over the period)."""
        return tick_stats(self.cycles, self.budget_cycles) | {"target": self.target.name,
                                                               "clock_hz": self.target.clock_hz}


def tick_stats(cycles: np.ndarray, budget: int) -> dict[str, Any]:
    """The live-accounting figures of a run's per-tick cycles against a period of ``budget`` cycles."""
    c = np.asarray(cycles, dtype=np.int64)
    if c.size == 0:
        return {"ticks": 0, "budget_cycles": budget, "cycles_max": None, "cycles_p99": None,
                "cycles_mean": None, "deadline_misses": 0, "load_max": None}
    return {"ticks": int(c.size), "budget_cycles": int(budget), "cycles_max": int(c.max()),
            "cycles_p99": float(np.percentile(c, 99)), "cycles_mean": float(c.mean()),
            "deadline_misses": int(np.count_nonzero(c > budget)), "load_max": float(c.max()) / budget}


@functools.lru_cache(maxsize=1)
def _host_q_conversions():
    """pfc_input_to_q / pfc_output_from_q of the host build (qconv.c, the conversions cext's
    fixed path runs on the host side of the tick), through ctypes."""
    lib = ctypes.CDLL(str(host_build(kernel_set("fixed"))))
    lib.shim_in_to_q.restype = None
    lib.shim_out_from_q.restype = None
    return lib


# ---------------------------------------------------------------- the controller in the MCU
class PilController:
    """``cext._kernels.AdrcController``'s interface, ticking in the processor's controller image.

    A host AdrcController of the same build is the mirror: its input struct is
    filled here (setpoints, arming, measurement), its output and state structs
    receive the MCU's after every tick, and its parameter vector is copied into
    the MCU's ``g_params`` (converted to Q on the host for the fixed build, as
    cext does) before the first tick after a change."""

    def __init__(self, processor: Processor, params=None) -> None:
        from cext import _kernels as k
        self._proc = processor
        self._fixed = processor.arithmetic == "fixed"
        self._mirror = m = k.AdrcController(params, kernels=processor.arithmetic)
        self._img = processor.controller_image
        self.params = m.params
        self.rotor_cmd, self.wrench, self.wrench_achieved = m.rotor_cmd, m.wrench, m.wrench_achieved
        self.att_ref, self.euler = m.att_ref, m.euler
        self._in = m.input_buffer
        self._out_words = m.output_buffer.view(np.uint32)
        state = m.q_state_buffer if self._fixed else m.state_buffer
        self._state_bytes = state.view(np.uint8)[:self._img.state_bytes]
        self._reset_fn = "pfc_ctrl_reset_q" if self._fixed else "pfc_ctrl_reset"
        if self._fixed:
            self._q_in = np.zeros_like(m.q_input_buffer)
            self._q_out = np.zeros_like(m.q_output_buffer)
            # the MCU reads Q words and writes Q words; the host converts, as cext's fixed path does
            self._ptrs = (self._q_in.ctypes.data, self._q_out.ctypes.data, state.ctypes.data)
            self._conv_ptrs = (ctypes.c_void_p(self._in.ctypes.data), ctypes.c_void_p(self._q_in.ctypes.data),
                               ctypes.c_void_p(self._q_out.ctypes.data), ctypes.c_void_p(m.output_buffer.ctypes.data))
        else:
            self._ptrs = (self._in.ctypes.data, m.output_buffer.ctypes.data, state.ctypes.data)
        self._dirty = True
        self.last_cycles = 0
        processor._controller = weakref.ref(self)
        self.reset()

    @property
    def kernels(self) -> str:
        """The processor's kernels name (``mcu:TARGET``)."""
        return self._proc.name

    # -- parameters, setpoints, arming: the mirror's input struct and parameter vector
    def set_param(self, name: str, value: float) -> None:
        self._mirror.set_param(name, value)
        self._dirty = True

    def get_param(self, name: str) -> float:
        return self._mirror.get_param(name)

    def set_params(self, values) -> None:
        self._mirror.set_params(values)
        self._dirty = True

    def params_changed(self) -> int:
        self._dirty = True
        return self._mirror.params_changed()

    def set_position_target(self, x: float, y: float, z: float, yaw: float) -> None:
        self._mirror.set_position_target(x, y, z, yaw)

    def set_attitude_target(self, roll: float, pitch: float, yaw: float, thrust_n: float) -> None:
        self._mirror.set_attitude_target(roll, pitch, yaw, thrust_n)

    def set_armed(self, armed: bool) -> None:
        self._mirror.set_armed(armed)

    @property
    def armed(self) -> bool:
        return self._mirror.armed

    @property
    def flags(self) -> int:
        return int(self._out_words[-1])

    @property
    def guard(self) -> float:
        return self._mirror.guard

    def _sync_params(self) -> None:
        img = self._img
        if self._fixed:
            self._mirror.params_changed()              # pfc_params_to_q on the host, as cext does
            data = self._mirror.q_params_buffer.tobytes()
        else:
            data = self._mirror.params.tobytes()
        img.machine.write(img.params_addr, data[:img.params_bytes])
        self._dirty = False

    def _pull_state(self) -> None:
        img = self._img
        self._state_bytes[:] = np.frombuffer(img.machine.read(img.state_addr, img.state_bytes), dtype=np.uint8)

    def reset(self) -> None:
        """pfc_ctrl_reset (pfc_ctrl_reset_q) in the MCU: channels re-seed from the next measurement."""
        if self._dirty:
            self._sync_params()
        img = self._img
        img.machine.call(self._reset_fn, img.state_addr, img.params_addr)
        self._pull_state()

    # -- the tick
    def tick(self, pos, vel, quat, omega, arm_len, fold) -> int:
        """One control tick in the MCU from float32 measurements; returns the flag bits."""
        b = self._in
        b[0:3] = pos
        b[3:6] = vel
        b[6:10] = quat
        b[10:13] = omega
        b[13:17] = arm_len
        b[17:21] = fold
        return self._run()

    def tick_packed(self, meas) -> int:
        """One tick from a packed float32 vector [pos3, vel3, quat4, omega3, len4, fold4] (21)."""
        self._in[0:21] = meas[0:21]
        return self._run()

    def _run(self) -> int:
        if self._dirty:
            self._sync_params()
        img = self._img
        if self._fixed:
            conv, (f_in, q_in, q_out, f_out) = self._proc._q_conv, self._conv_ptrs
            conv.shim_in_to_q(f_in, q_in)
            cycles = img.tick(*self._ptrs)
            conv.shim_out_from_q(q_out, f_out)
        else:
            cycles = img.tick(*self._ptrs)   # input struct in, output and state structs straight into the mirror
        self.last_cycles = cycles
        self._proc._controller_ran(cycles)
        return int(self._out_words[-1])

    def eso_state(self):
        """(z1[6], z2[6], z3[6], u[6]) from the MCU's state (mirrored after every tick)."""
        return self._mirror.eso_state()

    def td_state(self):
        """(v1[6], v2[6]) of the TDs from the MCU's state."""
        return self._mirror.td_state()

    @property
    def state_buffer(self) -> np.ndarray:
        return self._mirror.state_buffer


# ---------------------------------------------------------------- the estimator in the MCU
class PilEstimator:
    """``cext._kernels.Estimator``'s interface, stepping in the processor's estimator image.

    The host Estimator is the mirror: the firmware's drivers fill its input views,
    each step sends them (with the time and the ``updated`` bits) to the MCU and
    copies the MCU's output struct and state back into it; parameters go to the
    MCU's ``g_params`` at once (they take effect on the next tick, as on the host)."""

    def __init__(self, processor: Processor, params=None) -> None:
        from cext import _kernels as k
        self._proc = processor
        self._mirror = e = k.Estimator(params)
        self._img = processor.estimator_image
        self.params, self.sens_buffer, self.output_buffer, self.state_buffer = (
            e.params, e.sens_buffer, e.output_buffer, e.state_buffer)
        self.gyro, self.accel, self.mag, self.gps_pos, self.gps_vel = e.gyro, e.accel, e.mag, e.gps_pos, e.gps_vel
        self.pos, self.vel, self.quat, self.omega = e.pos, e.vel, e.quat, e.omega
        self.gyro_bias, self.accel_bias = e.gyro_bias, e.accel_bias
        self.var_pos, self.var_vel, self.var_att = e.var_pos, e.var_vel, e.var_att
        self.test_ratios, self.P, self.nominal = e.test_ratios, e.P, e.nominal
        self._n_sens = k.SENS_NFLOATS
        self._sens_words = e.sens_buffer.view(np.uint32)
        self._out_words = e.output_buffer.view(np.uint32)
        self._n_out = k.EST_OUTPUT_NFLOATS + 1            # the output struct; the shim appends the job
        self._state_bytes = e.state_buffer.view(np.uint8)[:self._img.state_bytes]
        self._words = np.zeros(2 + self._n_sens + 1, dtype=np.uint32)
        self._out = np.zeros(self._img.words_out, dtype=np.uint32)
        self._ptrs = (self._words.ctypes.data, self._out.ctypes.data, e.state_buffer.ctypes.data)
        self.last_cycles = 0
        self.reset()

    def _push_params(self) -> None:
        img = self._img
        img.machine.write(img.params_addr, self._mirror.params.tobytes()[:img.params_bytes])

    def _pull_state(self) -> None:
        img = self._img
        self._state_bytes[:] = np.frombuffer(img.machine.read(img.state_addr, img.state_bytes), dtype=np.uint8)

    def reset(self) -> None:
        """pfc_est_reset in the MCU: the next tick with a valid IMU sample re-aligns."""
        self._push_params()
        img = self._img
        img.machine.call("pfc_est_reset", img.state_addr, img.params_addr)
        self._mirror.reset()                  # the host side's output struct: zeros, unit quaternion
        self._pull_state()

    def set_param(self, name: str, value: float) -> None:
        self._mirror.set_param(name, value)
        self._push_params()

    def get_param(self, name: str) -> float:
        return self._mirror.get_param(name)

    def set_params(self, values) -> None:
        self._mirror.set_params(values)
        self._push_params()

    def step(self, time_usec: int, updated: int) -> int:
        """One tick in the MCU on the input views as filled by the caller; returns the status bits."""
        w = self._words
        n = self._n_sens
        self._sens_words[n] = updated
        w[0] = time_usec & 0xFFFFFFFF
        w[1] = time_usec >> 32
        w[2:] = self._sens_words[:n + 1]
        img = self._img
        cycles = img.tick(*self._ptrs)    # the state struct comes straight into the mirror
        self._out_words[:self._n_out] = self._out[:self._n_out]
        self.last_cycles = cycles
        self._proc._estimator_ran(cycles)
        return int(self._out_words[self._n_out - 1])

    def step_packed(self, time_usec: int, sens, updated: int) -> int:
        """One tick from a packed float32 vector in SENS_LAYOUT order."""
        self.sens_buffer[:self._n_sens] = sens[:self._n_sens]
        return self.step(time_usec, updated)

    def step_values(self, time_usec: int, gyro, accel, mag, baro_alt: float, gps_pos, gps_vel,
                    gps_eph: float, gps_epv: float, updated: int, gps_yaw: float = 0.0) -> int:
        """One tick from separate arrays and scalars, as cext's ``step_values``."""
        b = self.sens_buffer
        self.gyro[:] = gyro
        self.accel[:] = accel
        self.mag[:] = mag
        self.gps_pos[:] = gps_pos
        self.gps_vel[:] = gps_vel
        b[9], b[16], b[17], b[18] = baro_alt, gps_eph, gps_epv, gps_yaw
        return self.step(time_usec, updated)

    @property
    def status(self) -> int:
        return self._mirror.status

    @property
    def job(self) -> int:
        return self._mirror.job

    @property
    def initialised(self) -> bool:
        return self._mirror.initialised

    @property
    def baro_offset(self) -> float:
        return self._mirror.baro_offset


def parse_kernels(kernels: str) -> str:
    """The target name of an ``mcu:TARGET`` kernels name (ValueError otherwise)."""
    prefix, _, target = kernels.partition(":")
    if prefix != PREFIX or not target:
        raise ValueError(f"not an {PREFIX}:TARGET kernels name: {kernels!r}")
    return target


kernel_backends.register(PREFIX, Processor)
