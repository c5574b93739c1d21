"""Thumb-2 instruction classes and their cycle cost.

An instruction arrives as its address, size, mnemonic and operand text (decoded from the
image by :mod:`lab.mcu.disasm`); :func:`make_insn` gives it its class and the facts the
timing rules need.  Each executed instruction is put in one class (``alu``, ``load``,
``fp_mac``...); a target's cycle table (lab/targets/*.toml) prices the classes.  Costs that
depend on what ran before (load pipelining) or after (branch taken or not) are
applied by :func:`block_cost`, which sees the instructions of one basic block in
order and whether the block's final branch was taken.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

CONDS = {"eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le", "al"}

_ALU = """adc add addw adr and asr bfc bfi bic clz cmn cmp eor lsl lsr mov movw movt mvn neg orn orr
rbit rev rev16 revsh ror rrx rsb sbc sbfx ssat sub subw sxtb sxth sxtab sxtah teq tst ubfx usat uxtb uxth
uxtab uxtah sel qadd qsub qdadd qdsub sadd16 sadd8 ssub16 ssub8 uadd16 uadd8 usub16 usub8 pkhbt pkhtb
shadd16 uhadd16 qadd16 qsub16 qadd8 qsub8 ssat16 usat16 sxtb16 uxtb16 usad8 usada8 cpy""".split()
_MUL = "mul smulbb smulbt smultb smultt smulwb smulwt smuad smusd smmul smmulr".split()
_MLA = "mla mls smlabb smlabt smlatb smlatt smlawb smlawt smlad smlsd smmla smmls smmlar smmlsr".split()
_MUL_LONG = "smull umull".split()
_MAC_LONG = "smlal umlal umaal smlald smlsld smlalbb smlalbt smlaltb smlaltt".split()
_LOAD = "ldr ldrb ldrh ldrsb ldrsh ldrex ldrexb ldrexh ldrt ldrbt ldrht ldrsbt ldrsht".split()
_STORE = "str strb strh strex strexb strexh strt strbt strht".split()
_MULTIPLE = "ldm ldmia ldmfd ldmdb ldmea stm stmia stmea stmdb stmfd push pop".split()
_FP_ALU = """vadd vsub vmul vnmul vabs vneg vcmp vcmpe vcvt vcvtr vcvta vcvtn vcvtp vcvtm vmov vsel vseleq
vselge vselgt vselvs vmaxnm vminnm vrinta vrintn vrintp vrintm vrintr vrintx vrintz vcvtb vcvtt""".split()
_FP_MAC = "vmla vmls vnmla vnmls vfma vfms vfnma vfnms".split()
_FP_MULTIPLE = "vldm vldmia vldmdb vstm vstmia vstmdb vpush vpop".split()
_OTHER = "nop dsb dmb isb bkpt svc wfi wfe sev yield cpsid cpsie mrs msr udf pld pli".split()

CLASS_OF: dict[str, str] = {}
for _names, _klass in ((_ALU, "alu"), (_MUL, "mul"), (_MLA, "mla"), (_MUL_LONG, "mul_long"),
                       (_MAC_LONG, "mac_long"), (_LOAD, "load"), (_STORE, "store"),
                       (_MULTIPLE, "multiple"), (_FP_ALU, "fp_alu"), (_FP_MAC, "fp_mac"),
                       (_FP_MULTIPLE, "fp_multiple"), (_OTHER, "other")):
    for _n in _names:
        CLASS_OF[_n] = _klass
CLASS_OF.update({"sdiv": "div", "udiv": "div", "ldrd": "ldrd", "strd": "ldrd", "vdiv": "fp_div",
                 "vsqrt": "fp_sqrt", "vldr": "fp_load", "vstr": "fp_store", "vmrs": "fp_status",
                 "vmsr": "fp_status", "tbb": "table_branch", "tbh": "table_branch",
                 "b": "branch", "bl": "branch", "blx": "branch", "bx": "branch",
                 "cbz": "branch", "cbnz": "branch"})
for _c in ("it", "itt", "ite", "ittt", "itte", "itet", "itee", "itttt", "ittte", "ittet", "ittee",
           "itett", "itete", "iteet", "iteee"):
    CLASS_OF[_c] = "it"

#: classes that touch memory through the single-transfer load/store unit
_SINGLE_MEM = {"load", "store", "fp_load", "fp_store"}
#: register names as disassemblers print them -> one spelling (objdump says ``sl fp ip``,
#: capstone ``r10 r11 r12`` or ``sb sl fp ip``), so "wrote the base register" compares names
_REG_NAME = {"sb": "r9", "sl": "r10", "fp": "r11", "ip": "r12", "r13": "sp", "r14": "lr", "r15": "pc"}


@dataclass(frozen=True)
class Insn:
    """One decoded Thumb instruction."""

    address: int
    size: int
    mnemonic: str      # as the decoder prints it, e.g. "vmul.f32", "bne", "ldr.w"
    operands: str
    klass: str         # cycle class, "unknown" if not recognised
    base: str          # mnemonic with width, type, S and condition suffixes removed
    conditional_branch: bool = False
    writes_pc: bool = False        # a taken control transfer every time it executes
    nregs: int = 0                 # register count of LDM/STM/PUSH/POP/VLDM/VPUSH...
    double: bool = False           # operates on float64 (.f64 or a d-register arithmetic)
    dest: str = ""                 # first register written (ALU result, load destination): r0..r12, sp, lr, pc
    addr_base: str = ""            # address base register of a load/store, spelled the same way

    @property
    def fallthrough(self) -> int:
        return self.address + self.size


def _count_regs(operands: str) -> int:
    """Registers in a ``{r4-r7, lr}`` / ``{d8-d9}`` list; d registers count as two words."""
    m = re.search(r"\{([^}]*)\}", operands)
    if not m:
        return 0
    words = 0
    for item in m.group(1).split(","):
        item = item.strip()
        lo, _, hi = item.partition("-")
        n = 1
        if hi:
            n = int(re.sub(r"\D", "", hi)) - int(re.sub(r"\D", "", lo)) + 1
        words += n * (2 if lo.startswith("d") else 1)
    return words


def classify(mnemonic: str, operands: str) -> tuple[str, str, bool, bool]:
    """Return (class, base mnemonic, is_conditional_branch, writes_pc)."""
    head, _, dtype = mnemonic.partition(".")
    head = head.lower()
    if head in ("b", "bl", "blx", "bx"):
        return "branch", head, False, True
    if head in ("cbz", "cbnz"):
        return "branch", head, True, False
    if head.startswith("b") and head[1:] in CONDS:
        return "branch", "b", head[1:] != "al", head[1:] == "al"
    base = head
    for cand in (head, head[:-1] if head.endswith("s") else "",
                 head[:-2] if head[-2:] in CONDS else "",
                 head[:-3] if head[-2:] in CONDS and head[-3:-2] == "s" else ""):
        if cand in CLASS_OF:
            base = cand
            break
    klass = CLASS_OF.get(base, "unknown")
    # a condition suffix (inside an IT block): "bxle lr", "popne {r4, pc}" may fall through
    conditional = base != head and head[-2:] in CONDS and not head.endswith(base + "s")
    if klass == "branch":
        return "branch", base, conditional, not conditional
    ops = operands.replace(" ", "")
    writes_pc = False
    if klass == "multiple" and base in ("pop", "ldm", "ldmia", "ldmfd", "ldmdb", "ldmea") and "pc" in ops:
        writes_pc = True
    elif klass in ("alu", "load") and (ops.startswith("pc,") or ops == "pc"):
        writes_pc = True
    elif klass == "table_branch":
        writes_pc = True
    return klass, base, conditional and writes_pc, writes_pc


_NO_DEST = {"cmp", "cmn", "tst", "teq"}


def _registers(klass: str, base: str, ops: str) -> tuple[str, str]:
    """(destination register, address base register) as far as the timing rules need them."""
    first = ops.split(",")[0].strip() if ops else ""
    dest = first if klass in ("alu", "load", "fp_load", "mul", "mla") and base not in _NO_DEST else ""
    m = re.search(r"\[\s*(\w+)", ops)
    addr_base = m.group(1) if m and klass in _SINGLE_MEM | {"ldrd"} else ""
    return _REG_NAME.get(dest, dest), _REG_NAME.get(addr_base, addr_base)


def is_double(mnemonic: str) -> bool:
    """True for float64 arithmetic or conversion (printed with a ``.f64`` type).

    VPUSH/VPOP of d registers (callee-saved spills) and ``vmov`` of a d register to
    two core registers are data movement and do not count.
    """
    return ".f64" in mnemonic.lower()


def make_insn(address: int, size: int, mnemonic: str, operands: str) -> Insn:
    """One instruction from its printed form (mnemonic with suffixes, operand text)."""
    klass, base, cond, wpc = classify(mnemonic, operands)
    nregs = _count_regs(operands) if klass in ("multiple", "fp_multiple") else 0
    dest, addr_base = _registers(klass, base, operands)
    return Insn(address, size, mnemonic, operands, klass, base, cond, wpc, nregs, is_double(mnemonic),
                dest, addr_base)


def insn_cost(insn: Insn, table: dict[str, int], prev: Insn | None) -> int:
    """Cycles of one instruction, not counting a branch's taken/not-taken part.

    Load/store rules (Cortex-M3/M4 TRM "load/store timings"), on profiles with
    ``agu_interlock = 1``: a single load or store right after a load is pipelined (one
    cycle less, at least 1) unless its address uses that load's result; a load or store
    whose base register was written by the instruction just before stalls one cycle.
    Other profiles: any single load/store after another one is pipelined."""
    k = insn.klass
    if insn.double:
        return table.get("fp_double", table["other"])
    if k in _SINGLE_MEM:
        cost = table[k]
        if table.get("agu_interlock"):
            if prev is not None and prev.klass in ("alu", "mul", "mla") and prev.dest and \
                    prev.dest == insn.addr_base:
                return cost + 1
            if prev is not None and prev.klass in ("load", "fp_load") and prev.dest != insn.addr_base:
                return max(1, min(cost, table["load_pipelined"]))
            return cost
        if prev is not None and prev.klass in _SINGLE_MEM:
            return table["load_pipelined"]
        return cost
    if k == "multiple":
        return table["multiple_base"] + insn.nregs
    if k == "fp_multiple":
        return table["fp_multiple_base"] + insn.nregs
    if k == "branch":
        return 0                      # priced in block_cost once taken/not taken is known
    if k == "unknown":
        return table["other"]
    return table[k]


@dataclass(frozen=True)
class BlockCost:
    """Static facts of one executed basic block."""

    cycles_fallthrough: int   # cycles if the final branch (if any) is not taken, no FPU stall
    cycles_taken: int         # cycles if it is taken
    classes: dict[str, int]   # instruction count per class
    n_insns: int
    last: Insn | None
    costs: tuple[int, ...] = ()       # issue cycles per instruction (final branch excluded)
    fp: tuple[bool, ...] = ()         # instruction needs the FPU
    divsqrt_latency: tuple[int, ...] = ()   # >0: a VDIV/VSQRT that frees the FPU this late
    branch_fall: int = 0
    branch_taken: int = 0
    # derived once here, read for every executed block by the counter (see __post_init__)
    has_divsqrt: bool = field(init=False)       # a VDIV/VSQRT that keeps the FPU busy
    has_unknown: bool = field(init=False)       # an instruction of class "unknown"
    fallthrough: int = field(init=False)        # address after the last instruction, -1 if empty
    transfer: bool = field(init=False)          # ends in a branch or another write of the PC
    call: bool = field(init=False)              # ends in BL/BLX

    def __post_init__(self) -> None:
        last = self.last
        derived = {"has_divsqrt": any(self.divsqrt_latency), "has_unknown": "unknown" in self.classes,
                   "fallthrough": -1 if last is None else last.fallthrough,
                   "transfer": last is not None and (last.klass == "branch" or last.writes_pc),
                   "call": last is not None and last.klass == "branch" and last.base in ("bl", "blx")}
        for name, value in derived.items():
            object.__setattr__(self, name, value)


def block_cost(insns: list[Insn], table: dict[str, int]) -> BlockCost:
    """Price a straight-line run of instructions ending (maybe) in a branch.

    With ``fp_divsqrt_overlap = 1`` in the table (Cortex-M4F), VDIV/VSQRT issue in one
    cycle and keep the FPU busy for their full latency: later integer instructions run
    on, the next FPU instruction waits (see :func:`stream`)."""
    overlap = bool(table.get("fp_divsqrt_overlap", 0))
    classes: dict[str, int] = {}
    costs, fp, lat = [], [], []
    prev: Insn | None = None
    for insn in insns:
        key = "fp_double" if insn.double else insn.klass
        classes[key] = classes.get(key, 0) + 1
        c = insn_cost(insn, table, prev)
        is_ds = overlap and insn.klass in ("fp_div", "fp_sqrt") and not insn.double
        costs.append(1 if is_ds else c)
        lat.append(c if is_ds else 0)
        fp.append(insn.klass.startswith("fp_") or insn.double)
        prev = insn
    last = insns[-1] if insns else None
    fall = taken = 0
    if last is not None:
        extra = table["refill"]
        if last.klass == "branch":
            fall = table["branch"]
            taken = table["branch"] + extra
            if not last.conditional_branch:
                fall = taken
        elif last.writes_pc:
            # POP {pc}, LDR pc / TBB / MOV pc: a control transfer unless conditional and failed
            taken = extra if last.klass != "table_branch" else 0
            fall = 0 if last.conditional_branch else taken
    base, _ = stream_costs(costs, fp, lat, 0, 0)
    return BlockCost(base + fall, base + taken, classes, len(insns), last, tuple(costs), tuple(fp),
                     tuple(lat), fall, taken)


def stream_costs(costs, fp, lat, now: int, fpu_free: int) -> tuple[int, int]:
    """Advance the clock over one block's instructions; returns (now, fpu_free)."""
    for c, f, latency in zip(costs, fp, lat):
        if f and now < fpu_free:
            now = fpu_free              # the FPU is still busy with a divide / square root
        if latency:
            fpu_free = now + latency
        now += c
    return now, fpu_free


def stream(bc: BlockCost, taken: bool, now: int, fpu_free: int) -> tuple[int, int]:
    """Cycles of one executed block given the FPU's state; returns (now, fpu_free)."""
    if fpu_free <= now and not bc.has_divsqrt:
        return now + (bc.cycles_taken if taken else bc.cycles_fallthrough), fpu_free
    now, fpu_free = stream_costs(bc.costs, bc.fp, bc.divsqrt_latency, now, fpu_free)
    return now + (bc.branch_taken if taken else bc.branch_fall), fpu_free
