"""Execute a cross-built image in unicorn (Cortex-M, Thumb-2) and count what ran.

Two machines per image: a *fast* one without hooks for bit-exactness runs, and a
*counting* one with a basic-block hook.  Counting is by block, not by instruction:
each executed block is looked up in a cache of precomputed per-class counts and
cycles (:func:`lab.mcu.isa.block_cost`), and the address of the next block tells
whether the block's final branch was taken.  A shadow call stack (BL pushes the
return address, a branch to another function's entry is a tail call, reaching the
top return address pops) attributes every block to the functions active at the
time, so per-kernel figures are inclusive of callees.
"""
from __future__ import annotations

import bisect
import struct
from dataclasses import dataclass, field

from .build import CrossBuild, tool
from .elf import Elf
from .isa import BlockCost, Insn, block_cost, disassemble, stream

MAGIC_RETURN = 0x1FFF0000       # LR for harness calls: unicorn stops when PC gets here
SCRATCH = 0x30000000            # I/O buffers for shim_tick(in, out), outside the image
SCRATCH_BYTES = 0x10000
SCS_PAGE = 0xE000E000           # system control space page (CPACR lives at 0xE000ED88)
STACK_PAINT = 0xA5A5A5A5
PAINT_WINDOW = 16384            # bytes below the stack top painted before a traced tick


class EmulatorMissing(RuntimeError):
    """The unicorn package is not installed."""


def _unicorn():
    try:
        import unicorn
        from unicorn import arm_const
    except ImportError:
        raise EmulatorMissing("unicorn not installed; `pip install unicorn` "
                              "(or `pip install prunefc[mcu]`)") from None
    return unicorn, arm_const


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


def _round_up(n: int, to: int = 0x1000) -> int:
    return (n + to - 1) // to * to


class Machine:
    """One unicorn instance holding a loaded image, callable with AAPCS arguments."""

    def __init__(self, build: CrossBuild, counting: bool = False):
        uc_mod, arm = _unicorn()
        self._arm = arm
        self.build = build
        self.elf = Elf(build.elf)
        target = build.target
        uc = uc_mod.Uc(uc_mod.UC_ARCH_ARM, uc_mod.UC_MODE_THUMB | uc_mod.UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(getattr(arm, f"UC_CPU_ARM_{target.unicorn_cpu}"))
        uc.mem_map(target.flash_origin, _round_up(target.flash_bytes))
        uc.mem_map(target.ram_origin, _round_up(target.ram_bytes))
        uc.mem_map(SCS_PAGE, 0x1000)
        uc.mem_map(MAGIC_RETURN, 0x1000)
        uc.mem_map(SCRATCH, SCRATCH_BYTES)
        for seg in self.elf.segments:
            if seg.data:
                uc.mem_write(seg.paddr, seg.data)
        self.uc = uc
        self.stack_top = target.ram_origin + target.ram_bytes
        if "_ebss" not in self.elf.symbols:
            raise RuntimeError(f"{build.elf}: no _ebss symbol (linker script not ours?)")
        self.stack_floor = self.elf.symbols["_ebss"].value
        self.counting = counting
        self._trace: list[tuple[int, int]] = []
        self._entry_sp: list[int] = []
        self._recording = False
        if counting:
            uc.hook_add(uc_mod.UC_HOOK_BLOCK, self._on_block)
            tick = self.elf.symbols[build.kset.tick].start
            uc.hook_add(uc_mod.UC_HOOK_CODE, self._on_tick_entry, begin=tick, end=tick)
        if build.target.has_fpu:
            # what mcu_runtime_init does through the SCS, done on the CPU model too
            cpacr = uc.reg_read(arm.UC_ARM_REG_C1_C0_2)
            uc.reg_write(arm.UC_ARM_REG_C1_C0_2, cpacr | (0xF << 20))
        self.call("mcu_runtime_init")
        self.call("shim_init")
        self.words_in = self.call("shim_info", 1)
        self.words_out = self.call("shim_info", 2)
        self.state_bytes = self.call("shim_info", 0)
        self.state_addr = self.call("shim_state")

    def _on_block(self, uc, address, size, user_data):
        if self._recording:
            self._trace.append((address, size))

    def _on_tick_entry(self, uc, address, size, user_data):
        if self._recording:
            self._entry_sp.append(uc.reg_read(self._arm.UC_ARM_REG_SP))

    def call(self, name: str, *args: int) -> int:
        """Call a function with up to four integer/pointer arguments; return r0."""
        arm = self._arm
        uc = self.uc
        for reg, value in zip((arm.UC_ARM_REG_R0, arm.UC_ARM_REG_R1, arm.UC_ARM_REG_R2,
                               arm.UC_ARM_REG_R3), args):
            uc.reg_write(reg, value & 0xFFFFFFFF)
        uc.reg_write(arm.UC_ARM_REG_SP, self.stack_top)
        uc.reg_write(arm.UC_ARM_REG_LR, MAGIC_RETURN | 1)
        uc.emu_start(self.elf.address(name) | 1, MAGIC_RETURN)
        return uc.reg_read(arm.UC_ARM_REG_R0)

    def call_vfp(self, name: str, ints: tuple[int, ...] = (), floats: tuple[float, ...] = ()) -> float:
        """Call with AAPCS-VFP arguments (pointers in r0-r3, floats in s0-s15); return s0."""
        arm = self._arm
        for i, f in enumerate(floats):
            self.uc.reg_write(arm.UC_ARM_REG_S0 + i, struct.unpack("<I", struct.pack("<f", f))[0])
        self.call(name, *ints)
        return struct.unpack("<f", struct.pack("<I", self.uc.reg_read(arm.UC_ARM_REG_S0)))[0]

    def traced_call(self, name: str, ints: tuple[int, ...] = (), floats: tuple[float, ...] = ()):
        """call_vfp with the block trace recorded; returns (s0, r0, trace)."""
        self._trace = []
        self._recording = True
        try:
            f = self.call_vfp(name, ints, floats)
        finally:
            self._recording = False
        return f, self.uc.reg_read(self._arm.UC_ARM_REG_R0), self._trace

    def write(self, address: int, data: bytes) -> None:
        self.uc.mem_write(address, data)

    def read(self, address: int, n: int) -> bytes:
        return bytes(self.uc.mem_read(address, n))

    # -- the shim ABI -------------------------------------------------------------------
    def reset(self) -> None:
        """Re-initialise the kernel state (shim_init)."""
        self.call("shim_init")

    def tick(self, words_in: bytes) -> bytes:
        """One shim_tick(in, out) on raw 32-bit words; returns the output words."""
        self.uc.mem_write(SCRATCH, words_in)
        self.call("shim_tick", SCRATCH, SCRATCH + 0x8000)
        return bytes(self.uc.mem_read(SCRATCH + 0x8000, 4 * self.words_out))

    def state(self) -> bytes:
        """The raw bytes of the kernel state struct."""
        return bytes(self.uc.mem_read(self.state_addr, self.state_bytes))

    # -- counting ------------------------------------------------------------------------
    def traced_tick(self, words_in: bytes) -> tuple[bytes, list[tuple[int, int]], int]:
        """shim_tick with the block trace recorded and the stack painted.

        Returns (outputs, block trace, stack bytes used below SP at tick entry)."""
        if not self.counting:
            raise RuntimeError("traced_tick needs Machine(counting=True)")
        # paint a window below the stack top (whole free RAM is slow to paint every tick)
        paint_len = min(self.stack_top - self.stack_floor, PAINT_WINDOW) & ~3
        floor = self.stack_top - paint_len
        self.uc.mem_write(floor, struct.pack("<I", STACK_PAINT) * (paint_len // 4))
        self._trace = []
        self._entry_sp = []
        self._recording = True
        try:
            out = self.tick(words_in)
        finally:
            self._recording = False
        painted = bytes(self.uc.mem_read(floor, paint_len))
        pattern = struct.pack("<I", STACK_PAINT)
        lowest = self.stack_top
        for off in range(0, paint_len, 4):
            if painted[off:off + 4] != pattern:
                lowest = floor + off
                break
        if lowest == floor and floor > self.stack_floor:
            raise RuntimeError(f"stack use reached the {paint_len}-byte paint window; raise PAINT_WINDOW")
        entry_sp = self._entry_sp[0] if self._entry_sp else self.stack_top
        return out, self._trace, max(0, entry_sp - lowest)


class Counter:
    """Turns block traces of one image into :class:`TickProfile` figures."""

    def __init__(self, build: CrossBuild):
        self.build = build
        self.table = build.target.cycles
        self.insns, _ = disassemble(tool("objdump"), str(build.elf))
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
        frames: list[list] = [[entry, MAGIC_RETURN, 0]]    # [function, return address, cycles at entry]
        calls: list[tuple[str, int]] = []
        spans: list[tuple[str, int, int, int]] = []
        count_depth = 0 if entry == count else -1
        n_taken = 0
        clock = clock_prev = fpu_free = 0     # running clock of the whole trace, FPU busy-until
        funcs: dict[str, FunctionCost] = {}
        classes: dict[str, int] = {}
        unknown: dict[str, int] = {}
        total_cycles = total_insns = 0
        prev: BlockCost | None = None
        trace = [(a, s) for a, s in trace if s > 0]
        for i, (addr, size) in enumerate(trace):
            bc = self.block(addr, size)
            # 1. update the shadow call stack for the transfer that led here
            if prev is not None and prev.last is not None:
                last = prev.last
                if addr in self.entries and last.klass == "branch" and last.base in ("bl", "blx"):
                    frames.append([self.entries[addr], last.fallthrough, total_cycles])
                    if frames[-1][0] == count:
                        count_depth = len(frames) - 1
                    funcs.setdefault(self.entries[addr], FunctionCost()).calls += 1
                elif addr == frames[-1][1]:
                    done = frames.pop()
                    calls.append((done[0], total_cycles - done[2]))
                    spans.append((done[0], done[2], total_cycles, len(frames)))
                elif addr in self.entries and self.entries[addr] != frames[-1][0] and (
                        last.klass == "branch" or last.writes_pc):
                    calls.append((frames[-1][0], total_cycles - frames[-1][2]))
                    spans.append((frames[-1][0], frames[-1][2], total_cycles, len(frames) - 1))
                    frames[-1][0] = self.entries[addr]          # tail call
                    if frames[-1][0] == count:
                        count_depth = len(frames) - 1
                    frames[-1][2] = total_cycles
                    funcs.setdefault(self.entries[addr], FunctionCost()).calls += 1
            # 2. price the block (taken or not is known from the next block's address)
            nxt = trace[i + 1][0] if i + 1 < len(trace) else None
            taken = bc.last is None or nxt != bc.last.fallthrough
            clock, fpu_free = stream(bc, taken, clock, fpu_free)
            cycles, clock_prev = clock - clock_prev, clock
            active = {f[0] for f in frames}
            if count in active:
                if taken and bc.last is not None and (bc.last.klass == "branch" or bc.last.writes_pc):
                    n_taken += 1
                total_cycles += cycles
                total_insns += bc.n_insns
                self.executed.add((addr, size))
                for k, n in bc.classes.items():
                    classes[k] = classes.get(k, 0) + n
                for name in active:
                    fc = funcs.setdefault(name, FunctionCost())
                    fc.cycles += cycles
                    fc.instructions += bc.n_insns
                funcs[frames[-1][0]].self_cycles += cycles
                if "unknown" in bc.classes:
                    a = addr
                    while a < addr + size:
                        ins = self.insns[a]
                        if ins.klass == "unknown":
                            unknown[ins.mnemonic] = unknown.get(ins.mnemonic, 0) + 1
                        a += ins.size
            prev = bc
        inside = {k: v for k, v in funcs.items() if v.cycles}
        return TickProfile(total_cycles, total_insns, classes, inside, stack_bytes, unknown, calls, n_taken,
                           spans, count_depth)
