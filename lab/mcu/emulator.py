"""Execute a cross-built image in unicorn (Cortex-M, Thumb-2) and count what ran.

Two machines per image: a *fast* one without hooks for bit-exactness runs, and a
*counting* one with a basic-block hook.  Counting is by block, not by instruction:
each executed block is looked up in a cache of precomputed per-class counts and
cycles (:func:`lab.mcu.isa.block_cost`), and the address of the next block tells
whether the block's final branch was taken.  A shadow call stack (BL pushes the
return address, a branch to another function's entry is a tail call, reaching the
top return address pops) attributes every block to the functions active at the
time, so per-kernel figures are inclusive of callees.

The counting machine is two unicorn instances over the same host memory: calls that
are not recorded (resets, warm-up ticks, argument look-ups) run on the one without
hooks, and only recorded calls pay for a Python callback per block.
"""
from __future__ import annotations

import bisect
import ctypes
import struct
from dataclasses import dataclass, field

from .build import CrossBuild
from .deps import EmulatorMissing, require  # noqa: F401  (EmulatorMissing: raised from here, caught by callers)
from .disasm import disassemble
from .elf import Elf
from .isa import BlockCost, Insn, block_cost, stream

MAGIC_RETURN = 0x1FFF0000       # LR for harness calls: unicorn stops when PC gets here
SCRATCH = 0x30000000            # I/O buffers for shim_tick(in, out), outside the image
SCRATCH_BYTES = 0x10000
SCS_PAGE = 0xE000E000           # system control space page (CPACR lives at 0xE000ED88)
STACK_PAINT = 0xA5A5A5A5
PAINT_WINDOW = 16384            # bytes below the stack top painted before a traced tick
_PAINT_BYTE = struct.pack("<I", STACK_PAINT)[:1]
assert struct.pack("<I", STACK_PAINT) == _PAINT_BYTE * 4, "the stack scan needs a one-byte pattern"


@dataclass
class FunctionCost:
    """Inclusive (with callees) and self figures of one function in one tick."""

    cycles: int = 0
    instructions: int = 0
    self_cycles: int = 0
    calls: int = 0


@dataclass
class TickProfile:
    """What one call of the tick executed, with its estimated cycle cost."""

    cycles: int
    instructions: int
    classes: dict[str, int]
    functions: dict[str, FunctionCost]
    stack_bytes: int                  # deepest stack below SP at tick entry
    unknown_mnemonics: dict[str, int] = field(default_factory=dict)
    calls: list[tuple[str, int]] = field(default_factory=list)   # (function, inclusive cycles) per call
    taken_branches: int = 0           # control transfers priced with the refill penalty P
    spans: list[tuple[str, int, int, int]] = field(default_factory=list)  # (function, start, end, depth)
    count_depth: int = 0              # shadow-stack depth of the counted function

    def outermost(self, names) -> list[tuple[str, int, int]]:
        """Spans (name, start, end) of calls of ``names`` not nested in another such call."""
        spans = sorted(((n, s, e) for n, s, e, _ in self.spans if n in names), key=lambda x: (x[1], -x[2]))
        out, end = [], -1
        for n, s, e in spans:
            if s >= end:
                out.append((n, s, e))
                end = e
        return out


def _round_up(n: int, to: int = 0x1000) -> int:
    return (n + to - 1) // to * to


class Machine:
    """A loaded image in unicorn, callable with AAPCS arguments.

    ``counting=True`` adds the recording instance (block hook, tick-entry hook) that
    :meth:`traced_call` and :meth:`traced_tick` run on; every other call runs unhooked."""

    def __init__(self, build: CrossBuild, counting: bool = False):
        uc_mod = require("unicorn")
        arm = require("unicorn.arm_const")
        self._uc_mod = uc_mod
        self._arm = arm
        self.build = build
        self.elf = Elf(build.elf)
        target = build.target
        regions = [(target.flash_origin, _round_up(target.flash_bytes)),
                   (target.ram_origin, _round_up(target.ram_bytes)),
                   (SCS_PAGE, 0x1000), (MAGIC_RETURN, 0x1000), (SCRATCH, SCRATCH_BYTES)]
        # host memory both instances map (zero-filled, like mem_map); kept alive here
        self._memory = [ctypes.create_string_buffer(size) for _, size in regions] if counting else None
        self._fast = self._new_uc(regions)
        self._hooked = self._new_uc(regions) if counting else None
        self._last = self._fast         # the instance whose registers hold the last call's results
        for seg in self.elf.segments:
            if seg.data:
                self._fast.mem_write(seg.paddr, seg.data)
        self.stack_top = target.ram_origin + target.ram_bytes
        if "_ebss" not in self.elf.symbols:
            raise RuntimeError(f"{build.elf}: no _ebss symbol (linker script not ours?)")
        self.stack_floor = self.elf.symbols["_ebss"].value
        self.counting = counting
        self._trace: list[tuple[int, int]] = []
        self._entry_sp: list[int] = []
        self._recording = False
        if counting:
            self._hooked.hook_add(uc_mod.UC_HOOK_BLOCK, self._on_block)
            tick = self.elf.symbols[build.kset.tick].start
            self._hooked.hook_add(uc_mod.UC_HOOK_CODE, self._on_tick_entry, begin=tick, end=tick)
        self.call("mcu_runtime_init")
        self.call("shim_init")
        self.words_in = self.call("shim_info", 1)
        self.words_out = self.call("shim_info", 2)
        self.state_bytes = self.call("shim_info", 0)
        self.state_addr = self.call("shim_state")

    def _new_uc(self, regions: list[tuple[int, int]]):
        uc_mod, arm = self._uc_mod, self._arm
        uc = uc_mod.Uc(uc_mod.UC_ARCH_ARM, uc_mod.UC_MODE_THUMB | uc_mod.UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(getattr(arm, f"UC_CPU_ARM_{self.build.target.unicorn_cpu}"))
        for i, (address, size) in enumerate(regions):
            if self._memory is None:
                uc.mem_map(address, size)
            else:
                uc.mem_map_ptr(address, size, uc_mod.UC_PROT_ALL, ctypes.addressof(self._memory[i]))
        if self.build.target.has_fpu:
            # what mcu_runtime_init does through the SCS, done on the CPU model too
            cpacr = uc.reg_read(arm.UC_ARM_REG_C1_C0_2)
            uc.reg_write(arm.UC_ARM_REG_C1_C0_2, cpacr | (0xF << 20))
        return uc

    @property
    def uc(self):
        """The unicorn instance that ran the last call (read its result registers here)."""
        return self._last

    def _on_block(self, uc, address, size, user_data):
        # only the hooked instance calls this, and it runs recorded calls only
        self._trace.append((address, size))

    def _on_tick_entry(self, uc, address, size, user_data):
        self._entry_sp.append(uc.reg_read(self._arm.UC_ARM_REG_SP))

    def _run(self, name: str, ints: tuple[int, ...], floats: tuple[float, ...]):
        arm = self._arm
        uc = self._hooked if self._recording else self._fast
        self._last = uc
        for i, f in enumerate(floats):
            uc.reg_write(arm.UC_ARM_REG_S0 + i, struct.unpack("<I", struct.pack("<f", f))[0])
        for reg, value in zip((arm.UC_ARM_REG_R0, arm.UC_ARM_REG_R1, arm.UC_ARM_REG_R2,
                               arm.UC_ARM_REG_R3), ints):
            uc.reg_write(reg, value & 0xFFFFFFFF)
        uc.reg_write(arm.UC_ARM_REG_SP, self.stack_top)
        uc.reg_write(arm.UC_ARM_REG_LR, MAGIC_RETURN | 1)
        uc.emu_start(self.elf.address(name) | 1, MAGIC_RETURN)
        return uc

    def call(self, name: str, *args: int) -> int:
        """Call a function with up to four integer/pointer arguments; return r0."""
        return self._run(name, args, ()).reg_read(self._arm.UC_ARM_REG_R0)

    def call_vfp(self, name: str, ints: tuple[int, ...] = (), floats: tuple[float, ...] = ()) -> float:
        """Call with AAPCS-VFP arguments (pointers in r0-r3, floats in s0-s15); return s0."""
        uc = self._run(name, ints, floats)
        return struct.unpack("<f", struct.pack("<I", uc.reg_read(self._arm.UC_ARM_REG_S0)))[0]

    def traced_call(self, name: str, ints: tuple[int, ...] = (), floats: tuple[float, ...] = ()):
        """call_vfp with the block trace recorded; returns (s0, r0, trace)."""
        if not self.counting:
            raise RuntimeError("traced_call needs Machine(counting=True)")
        self._trace = []
        self._recording = True
        try:
            f = self.call_vfp(name, ints, floats)
        finally:
            self._recording = False
        return f, self.uc.reg_read(self._arm.UC_ARM_REG_R0), self._trace

    def write(self, address: int, data: bytes) -> None:
        self._fast.mem_write(address, data)        # memory is shared by both instances

    def read(self, address: int, n: int) -> bytes:
        return bytes(self._fast.mem_read(address, n))

    # -- the shim ABI -------------------------------------------------------------------
    def reset(self) -> None:
        """Re-initialise the kernel state (shim_init)."""
        self.call("shim_init")

    def tick(self, words_in: bytes) -> bytes:
        """One shim_tick(in, out) on raw 32-bit words; returns the output words."""
        self._fast.mem_write(SCRATCH, words_in)
        self.call("shim_tick", SCRATCH, SCRATCH + 0x8000)
        return bytes(self._fast.mem_read(SCRATCH + 0x8000, 4 * self.words_out))

    def state(self) -> bytes:
        """The raw bytes of the kernel state struct."""
        return bytes(self._fast.mem_read(self.state_addr, self.state_bytes))

    # -- counting ------------------------------------------------------------------------
    def traced_tick(self, words_in: bytes) -> tuple[bytes, list[tuple[int, int]], int]:
        """shim_tick with the block trace recorded and the stack painted.

        Returns (outputs, block trace, stack bytes used below SP at tick entry)."""
        if not self.counting:
            raise RuntimeError("traced_tick needs Machine(counting=True)")
        # paint a window below the stack top (whole free RAM is slow to paint every tick)
        paint_len = min(self.stack_top - self.stack_floor, PAINT_WINDOW) & ~3
        floor = self.stack_top - paint_len
        self._fast.mem_write(floor, struct.pack("<I", STACK_PAINT) * (paint_len // 4))
        self._trace = []
        self._entry_sp = []
        self._recording = True
        try:
            out = self.tick(words_in)
        finally:
            self._recording = False
        painted = bytes(self._fast.mem_read(floor, paint_len))
        # the paint word repeats one byte, so the lowest overwritten word is the one that
        # holds the first byte that differs from it
        untouched = len(painted) - len(painted.lstrip(_PAINT_BYTE))
        lowest = self.stack_top if untouched == paint_len else floor + (untouched & ~3)
        if lowest == floor and floor > self.stack_floor:
            raise RuntimeError(f"stack use reached the {paint_len}-byte paint window; raise PAINT_WINDOW")
        entry_sp = self._entry_sp[0] if self._entry_sp else self.stack_top
        return out, self._trace, max(0, entry_sp - lowest)


class Counter:
    """Turns block traces of one image into :class:`TickProfile` figures."""

    def __init__(self, build: CrossBuild):
        self.build = build
        self.table = build.target.cycles
        self.insns = disassemble(build.elf)
        elf = Elf(build.elf)
        self.funcs = elf.functions()
        self.starts = [f.start for f in self.funcs]
        self.entries = {f.start: f.name for f in self.funcs}
        self.tick_name = build.kset.tick
        self._blocks: dict[tuple[int, int], BlockCost] = {}
        self.executed: set[tuple[int, int]] = set()    # blocks executed inside the counted function

    def coverage(self, functions: list[str]) -> dict[str, tuple[int, int]]:
        """(instructions executed, instructions in the function) over every profile so far."""
        done: set[int] = set()
        for addr, size in self.executed:
            a = addr
            while a < addr + size:
                done.add(a)
                a += self.insns[a].size
        out = {}
        for f in self.funcs:
            if f.name in functions:
                # alignment NOPs between functions are never executed by design
                own = [a for a, i in self.insns.items()
                       if f.start <= a < f.start + f.size and i.base != "nop"]
                out[f.name] = (sum(1 for a in own if a in done), len(own))
        return out

    def function_at(self, address: int) -> str | None:
        i = bisect.bisect_right(self.starts, address) - 1
        if i >= 0 and address < self.funcs[i].start + self.funcs[i].size:
            return self.funcs[i].name
        return None

    def block(self, address: int, size: int) -> BlockCost:
        key = (address, size)
        bc = self._blocks.get(key)
        if bc is None:
            seq: list[Insn] = []
            a = address
            while a < address + size:
                insn = self.insns.get(a)
                if insn is None:
                    raise RuntimeError(f"no decoded instruction at {a:#x} (block {address:#x}+{size})")
                seq.append(insn)
                a += insn.size
            bc = block_cost(seq, self.table)
            self._blocks[key] = bc
        return bc

    def profile(self, trace: list[tuple[int, int]], stack_bytes: int, entry: str = "shim_tick",
                count: str | None = None) -> TickProfile:
        """Attribute a block trace to functions and price the part spent inside ``count``.

        ``entry`` is the function the trace starts in (the harness's call target);
        ``count`` defaults to the kernel set's tick function."""
        count = count or self.tick_name
        blocks, entries = self._blocks, self.entries
        frames: list[list] = [[entry, MAGIC_RETURN, 0]]    # [function, return address, cycles at entry]
        calls: list[tuple[str, int]] = []
        spans: list[tuple[str, int, int, int]] = []
        count_depth = 0 if entry == count else -1
        n_taken = 0
        clock = fpu_free = 0                  # running clock of the whole trace, FPU busy-until
        funcs: dict[str, FunctionCost] = {}
        unknown: dict[str, int] = {}
        total_cycles = total_insns = 0
        counted: dict[tuple[int, int], int] = {}    # block -> times counted, in first-seen order
        # The shadow stack changes only at calls and returns.  Between two changes (an
        # epoch) the active functions are fixed, so their inclusive figures are added once
        # per epoch instead of once per block.
        inside = entry == count               # is ``count`` on the shadow stack
        epoch_cycles = epoch_insns = 0        # total_cycles / total_insns when the epoch began

        def close_epoch() -> None:
            # only the entry frame's function can be new to ``funcs`` here (calls and tail
            # calls add theirs), so the insertion order is the one of a per-block update
            for name in {f[0] for f in frames}:
                fc = funcs.setdefault(name, FunctionCost())
                fc.cycles += total_cycles - epoch_cycles
                fc.instructions += total_insns - epoch_insns
            funcs[frames[-1][0]].self_cycles += total_cycles - epoch_cycles

        prev: BlockCost | None = None
        trace = [(a, s) for a, s in trace if s > 0]
        n = len(trace)
        for i in range(n):
            key = trace[i]
            addr = key[0]
            bc = blocks.get(key)
            if bc is None:
                bc = self.block(*key)
            # 1. update the shadow call stack for the transfer that led here
            if prev is not None and prev.last is not None and (addr == frames[-1][1] or addr in entries):
                if inside:
                    close_epoch()
                epoch_cycles, epoch_insns = total_cycles, total_insns
                if addr in entries and prev.call:
                    frames.append([entries[addr], prev.fallthrough, total_cycles])
                    if frames[-1][0] == count:
                        count_depth = len(frames) - 1
                    funcs.setdefault(entries[addr], FunctionCost()).calls += 1
                elif addr == frames[-1][1]:
                    done = frames.pop()
                    calls.append((done[0], total_cycles - done[2]))
                    spans.append((done[0], done[2], total_cycles, len(frames)))
                elif addr in entries and entries[addr] != frames[-1][0] and prev.transfer:
                    calls.append((frames[-1][0], total_cycles - frames[-1][2]))
                    spans.append((frames[-1][0], frames[-1][2], total_cycles, len(frames) - 1))
                    frames[-1][0] = entries[addr]          # tail call
                    if frames[-1][0] == count:
                        count_depth = len(frames) - 1
                    frames[-1][2] = total_cycles
                    funcs.setdefault(entries[addr], FunctionCost()).calls += 1
                inside = any(f[0] == count for f in frames)
            # 2. price the block (taken or not is known from the next block's address)
            taken = (trace[i + 1][0] if i + 1 < n else None) != bc.fallthrough
            if fpu_free <= clock and not bc.has_divsqrt:
                cycles = bc.cycles_taken if taken else bc.cycles_fallthrough
                clock += cycles
            else:
                now, fpu_free = stream(bc, taken, clock, fpu_free)
                cycles, clock = now - clock, now
            if inside:
                if taken and bc.transfer:
                    n_taken += 1
                total_cycles += cycles
                total_insns += bc.n_insns
                counted[key] = counted.get(key, 0) + 1
                if bc.has_unknown:
                    a = addr
                    while a < addr + key[1]:
                        ins = self.insns[a]
                        if ins.klass == "unknown":
                            unknown[ins.mnemonic] = unknown.get(ins.mnemonic, 0) + 1
                        a += ins.size
            prev = bc
        if inside:
            close_epoch()
        self.executed.update(counted)
        # per-class counts in order of first appearance, as a per-block sum would have them
        classes: dict[str, int] = {}
        for key, times in counted.items():
            for k, c in blocks[key].classes.items():
                classes[k] = classes.get(k, 0) + c * times
        inside_funcs = {k: v for k, v in funcs.items() if v.cycles}
        return TickProfile(total_cycles, total_insns, classes, inside_funcs, stack_bytes, unknown, calls, n_taken,
                           spans, count_depth)
