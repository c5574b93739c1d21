"""The capstone decoder and the pyelftools reader checked against GNU binutils.

Oracle: ``arm-none-eabi-objdump -d`` text (what the harness used to parse) and ``nm``.
Every instruction of every image the harness builds, of every kernel object it checks,
and of an assembly listing with one instance of each instruction form the cycle
classes name, must get the same class and the same timing facts both ways.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest
from support.mcu import require_mcu_tools

pytestmark = pytest.mark.mcu

#: kernel sets and the targets they are built for (the profiles' own and the harness's)
BUILDS = [("stm32f405", "float32"), ("stm32h743", "float32"), ("stm32f103", "fixed"),
          ("stm32f405", "selftest"), ("stm32h743", "selftest"), ("stm32f103", "selftest"),
          ("stm32f103", "selftest_q")]

#: the same instruction printed as the base encoding (objdump) or the UAL preferred
#: alias (capstone): same class, operands and timing facts, another base mnemonic
ALIASES = {("stmdb", "push"), ("ldmia", "pop"), ("ldmia", "ldm"), ("stmia", "stm"),
           ("mov", "lsl"), ("mov", "lsr"), ("mov", "asr"), ("mov", "ror"), ("mov", "rrx"),
           ("neg", "rsb"), ("add", "adr"), ("addw", "adr"), ("sub", "adr"), ("subw", "adr")}

_LINE = re.compile(r"^\s*([0-9a-f]+):\s+((?:[0-9a-f]{4}\s?){1,2})\s+(\S+)\s*(.*)$")
_SECTION = re.compile(r"^Disassembly of section (\S+):$")


def objdump_insns(path: Path) -> dict[str, dict]:
    """{section: {address: Insn}} from ``objdump -d`` text, as the harness once read it."""
    from lab.mcu.isa import make_insn
    text = subprocess.run([shutil.which("arm-none-eabi-objdump"), "-d", str(path)], check=True,
                          capture_output=True, text=True).stdout
    out: dict[str, dict] = {}
    section: dict = {}
    for line in text.splitlines():
        m = _SECTION.match(line)
        if m:
            section = out.setdefault(m.group(1), {})
            continue
        if line.count("\t") < 2:          # labels, and hex dumps of data ($d) regions
            continue
        m = _LINE.match(line)
        if not m or m.group(3).startswith("."):    # .word / .short literal data
            continue
        addr = int(m.group(1), 16)
        ops = m.group(4).split(";")[0].split("@")[0].strip()      # objdump's comments
        section[addr] = make_insn(addr, 2 * len(m.group(2).split()), m.group(3), ops)
    return out


def _facts(i) -> tuple:
    return (i.size, i.klass, i.conditional_branch, i.writes_pc, i.nregs, i.double, i.dest, i.addr_base)


def assert_same_decoding(path: Path) -> int:
    """Every objdump instruction decoded by capstone with the same class and facts; what
    capstone alone decodes is zero padding (objdump prints ``...`` for zero runs)."""
    from lab.mcu.disasm import disassemble_sections
    from lab.mcu.elf import Elf
    ref = objdump_insns(path)
    got = disassemble_sections(path)
    assert set(got) <= set(ref), f"{path.name}: sections objdump does not disassemble"
    raw = {r.address: r.data for r in Elf(path).code_ranges()}
    n = 0
    for section, insns in ref.items():
        mine = got.get(section, {})
        for addr, r in insns.items():
            g = mine.get(addr)
            where = f"{path.name} {section} {addr:#x}: objdump `{r.mnemonic} {r.operands}`"
            assert g is not None, f"{where}: not decoded"
            assert _facts(g) == _facts(r), f"{where}, capstone `{g.mnemonic} {g.operands}`"
            assert g.base == r.base or (r.base, g.base) in ALIASES, \
                f"{where}, capstone `{g.mnemonic} {g.operands}`: base {g.base} vs {r.base}"
            n += 1
        for addr in set(mine) - set(insns):
            start = max(a for a in raw if a <= addr)
            chunk = raw[start][addr - start:addr - start + mine[addr].size]
            assert chunk == bytes(len(chunk)), f"{path.name} {section} {addr:#x}: only capstone decodes it"
    return n


def _build(target: str, kernels: str):
    require_mcu_tools()
    from lab.mcu.build import cross_build, kernel_set
    from lab.mcu.targets import load_target
    kset = kernel_set(kernels)
    if not kset.sources:
        pytest.skip(f"kernel set {kernels} has no sources in this tree")
    return cross_build(load_target(target), kset)


@pytest.mark.parametrize("target,kernels", BUILDS)
def test_image_decodes_as_objdump_does(target, kernels):
    """The linked image (what the counter prices) and every kernel object (what the
    symbol check scans for .f64 and FPU instructions)."""
    build = _build(target, kernels)
    assert assert_same_decoding(build.elf) > 100
    for obj in build.kernel_objects:
        assert_same_decoding(obj)


@pytest.mark.parametrize("target,kernels", BUILDS)
def test_symbols_read_as_nm_does(target, kernels):
    """Undefined and defined names of each kernel object, and the image's function addresses."""
    from lab.mcu.elf import Elf
    build = _build(target, kernels)
    nm = shutil.which("arm-none-eabi-nm")
    for obj in build.kernel_objects:
        lines = [ln.split() for ln in subprocess.run([nm, str(obj)], check=True, capture_output=True,
                                                      text=True).stdout.splitlines()]
        elf = Elf(obj)
        assert elf.undefined == [p[1] for p in lines if len(p) == 2 and p[0] == "U"], obj.name
        assert elf.defined == {p[2] for p in lines if len(p) == 3}, obj.name
    image = Elf(build.elf)
    text = subprocess.run([nm, str(build.elf)], check=True, capture_output=True, text=True).stdout
    funcs = {f.name: f.value for f in image.functions()}
    for value, kind, name in (ln.split() for ln in text.splitlines() if len(ln.split()) == 3):
        if kind in "Tt" and name in funcs:
            assert funcs[name] & ~1 == int(value, 16) & ~1, name
    assert image.address(build.kset.tick) & 1           # Thumb bit set, ready to call


# One of each instruction form the cycle classes name (Armv7E-M with FPv5-D16: a superset
# of the M3, M4F and M7 profiles), the IT-block forms the kernels use (conditional
# branches, returns and loads in an IT block), and PC writes of every kind.
LISTING = """
    adds r0, r1, r2; add.w r0, r1, #1; addw r0, r1, #4095; adc r0, r1; adr r0, lbl
    and r0, r1; asrs r0, r1, #3; asr.w r0, r1, r2; bfc r0, #1, #2; bfi r0, r1, #1, #2
    bic r0, r1; clz r0, r1; cmn r0, r1; cmp r0, #3; cmp.w r8, #3; eors r0, r1
    lsls r0, r1, #2; lsr.w r0, r1, r2; mov r0, r1; mov r8, r9; movs r0, #1
    mov.w r0, r1, lsl #2; mov.w r0, r1, asr #2; mov.w r0, r1, rrx; mov.w r0, r1, ror #3
    movw r0, #0x1234; movt r0, #0x1234; mvns r0, r1; negs r0, r1; orn r0, r1, r2; orrs r0, r1
    rbit r0, r1; rev r0, r1; rev16 r0, r1; revsh r0, r1; ror r0, r1, #3; rrx r0, r1
    rsb r0, r1, #5; sbcs r0, r1; sbfx r0, r1, #2, #3; ssat r0, #8, r1; subs r0, r1, #1
    subw r0, r1, #4095; sub sp, #16; add sp, #16; sxtb r0, r1; sxth r0, r1; sxtab r0, r1, r2
    teq r0, r1; tst r0, r1; ubfx r0, r1, #2, #3; usat r0, #8, r1; uxtb r0, r1; uxth r0, r1
    uxtah r0, r1, r2; sel r0, r1, r2; qadd r0, r1, r2; qdsub r0, r1, r2; sadd16 r0, r1, r2
    uadd8 r0, r1, r2; pkhbt r0, r1, r2, lsl #3; pkhtb r0, r1, r2, asr #3; shadd16 r0, r1, r2
    ssat16 r0, #4, r1; sxtb16 r0, r1; usad8 r0, r1, r2; usada8 r0, r1, r2, r3
    muls r0, r1, r0; mul r0, r1, r2; smulbb r0, r1, r2; smultt r0, r1, r2; smulwb r0, r1, r2
    smuad r0, r1, r2; smmul r0, r1, r2; smmulr r0, r1, r2; mla r0, r1, r2, r3
    mls r0, r1, r2, r3; smlabb r0, r1, r2, r3; smlawt r0, r1, r2, r3; smlad r0, r1, r2, r3
    smmla r0, r1, r2, r3; smmls r0, r1, r2, r3; smull r0, r1, r2, r3; umull r0, r1, r2, r3
    smlal r0, r1, r2, r3; umlal r0, r1, r2, r3; umaal r0, r1, r2, r3; smlald r0, r1, r2, r3
    smlalbb r0, r1, r2, r3; sdiv r0, r1, r2; udiv r0, r1, r2
    ldr r0, [r1]; ldr r0, [r1, #4]; ldr.w r0, [r1, #4]; ldr r0, [r1, r2]
    ldr.w r0, [r1, r2, lsl #2]; ldr r0, lbl; ldr r0, [r1], #4; ldr r0, [r1, #4]!
    ldr.w r11, [r12, #8]; ldrb r0, [r1]; ldrh r0, [r1]; ldrsb r0, [r1, r2]; ldrsh r0, [r1, r2]
    ldrex r0, [r1]; ldrexb r0, [r1]; ldrt r0, [r1, #4]; ldrbt r0, [r1, #4]; ldrsht r0, [r1, #4]
    str r0, [r1]; str.w r0, [r1, #-4]!; str.w r9, [r10, #4]; strb r0, [r1]; strh r0, [r1]
    strex r0, r2, [r1]; strt r0, [r1, #4]; ldrd r0, r1, [r2, #8]; strd r0, r1, [r2, #8]
    ldm r0!, {r1, r2}; ldm.w r0, {r1, r2}; ldmdb r0, {r1, r2}; stm r0!, {r1, r2}
    stmdb r0!, {r1, r2}; push {r4, lr}; push.w {r4, r8, lr}; push.w {r4}; str r4, [sp, #-4]!
    pop {r4}; pop.w {r4, r8}; pop.w {r4}; ldr r4, [sp], #4; stmdb sp!, {r4, r5}
    ldmia sp!, {r4, r5}; ldmia.w sp!, {r4, r5}
    vadd.f32 s0, s1, s2; vsub.f32 s0, s1, s2; vmul.f32 s0, s1, s2; vnmul.f32 s0, s1, s2
    vabs.f32 s0, s1; vneg.f32 s0, s1; vcmp.f32 s0, s1; vcmp.f32 s0, #0; vcmpe.f32 s0, s1
    vcmpe.f32 s0, #0; vcvt.s32.f32 s0, s1; vcvt.u32.f32 s0, s1; vcvt.f32.s32 s0, s1
    vcvt.f32.u32 s0, s1; vcvtr.s32.f32 s0, s1; vcvt.s32.f32 s0, s0, #16; vcvt.f32.s32 s0, s0, #16
    vcvta.s32.f32 s0, s1; vcvtn.s32.f32 s0, s1; vcvtp.u32.f32 s0, s1; vcvtm.s32.f32 s0, s1
    vcvtb.f32.f16 s0, s1; vcvtt.f16.f32 s0, s1; vmov.f32 s0, s1; vmov.f32 s0, #1.0
    vmov.f32 s0, #-0.5; vmov s0, r1; vmov r0, s1; vmov r0, r1, s2, s3; vmov s2, s3, r0, r1
    vmov r0, r1, d2; vmov d2, r0, r1; vmov.32 r0, d1[1]; vmov.32 d1[0], r0
    vselge.f32 s0, s1, s2; vseleq.f32 s0, s1, s2; vselgt.f32 s0, s1, s2; vselvs.f32 s0, s1, s2
    vmaxnm.f32 s0, s1, s2; vminnm.f32 s0, s1, s2; vrinta.f32 s0, s1; vrintn.f32 s0, s1
    vrintp.f32 s0, s1; vrintm.f32 s0, s1; vrintr.f32 s0, s1; vrintx.f32 s0, s1; vrintz.f32 s0, s1
    vmla.f32 s0, s1, s2; vmls.f32 s0, s1, s2; vnmla.f32 s0, s1, s2; vnmls.f32 s0, s1, s2
    vfma.f32 s0, s1, s2; vfms.f32 s0, s1, s2; vfnma.f32 s0, s1, s2; vfnms.f32 s0, s1, s2
    vdiv.f32 s0, s1, s2; vsqrt.f32 s0, s1
    vldr s0, [r0, #4]; vldr s0, lbl; vldr d0, [r0, #8]; vstr s0, [r0, #4]; vstr d0, [r0, #8]
    vldmia r0, {s0-s3}; vldmia r0!, {s0-s3}; vldmdb r0!, {s0-s3}; vstmia r0, {s0-s3}
    vstmia r0!, {s0, s1}; vstmdb r0!, {s0, s1}; vldmia r0!, {d0-d1}; vpush {s16-s17}
    vpush {d8-d9}; vpop {d8-d9}; vpop {s16}
    vmrs APSR_nzcv, fpscr; vmrs r0, fpscr; vmsr fpscr, r0
    vadd.f64 d0, d1, d2; vmul.f64 d0, d1, d2; vdiv.f64 d0, d1, d2; vsqrt.f64 d0, d1
    vcvt.f64.f32 d0, s1; vcvt.f32.f64 s0, d1; vcvt.s32.f64 s0, d1; vmov.f64 d0, d1
    vmov.f64 d0, #1.0; vcmpe.f64 d0, #0; vfma.f64 d0, d1, d2; vabs.f64 d0, d1
    nop; nop.w; dsb sy; dmb sy; isb sy; bkpt #1; svc #1; wfi; wfe; sev; yield
    cpsid i; cpsie i; mrs r0, PRIMASK; msr PRIMASK, r0; udf #0; pld [r0]
lbl:
    b 1f
1:  b.w 2f
2:  bl f; blx r0; bx lr; cbz r0, 3f
3:  cbnz r0, 4f
4:  beq 5f
5:  bne.w 6f
6:  bhs 7f
7:  blo 7b; bhi 7b; bls 7b; bge 7b; blt 7b; bgt 7b; ble 7b; bmi 7b; bpl 7b; bvs 7b; bvc 7b
    tbb [pc, r0]; tbh [pc, r0, lsl #1]; mov pc, lr; add pc, r0; ldr pc, [sp], #4
    ldr.w pc, [r0, #4]; pop {r4, pc}; pop.w {r4, r8, pc}; pop.w {pc}; ldmia.w sp!, {r4, pc}
    ldm r0, {r1, pc}
    itt eq; moveq r0, #1; addeq r0, r1
    ite ne; movne r0, #1; moveq r0, #2
    it gt; movsgt.w r0, r1, lsl #1
    it lt; neglt r0, r0
    it ne; bxne lr
    it eq; popeq {r4, pc}
    it le; ldrle pc, [sp], #4
    it ne; ldrne.w r0, [r1, r2, lsl #2]
    it mi; vldrmi s0, [r0]
    it gt; vmovgt.f32 s0, s1
    it ge; vmovge.f32 s0, #1.0
    ittee hi; addhi r0, r1; subhi r0, r1; addls r0, r1; subls r0, r1
    itttt cs; movcs r0, r1; movcs r0, r1; movcs r0, r1; movcs r0, r1
    iteet ne; movne r0, r1; moveq r0, r1; moveq r0, r1; movne r0, r1
    it eq; beq.w f
    it ne; bne 8f
8:  it ne; blne f
    it eq; moveq pc, lr
    it eq; ldmeq r0, {r1, pc}
    it ge; strdge r0, r1, [r2]
    it lt; mullt r0, r1, r0
    it vs; vaddvs.f32 s0, s1, s2
    it mi; vpopmi {d8}
    it pl; tbbpl [r0, r1]
    .align 2
    .word 0x12345678
"""


def test_every_instruction_form_decodes_as_objdump_does(tmp_path):
    require_mcu_tools()
    src = tmp_path / "forms.S"
    src.write_text(".syntax unified\n.thumb\n.text\n.global f\n.type f, %function\n.thumb_func\nf:\n"
                   + textwrap.dedent(LISTING) + ".size f, .-f\n")
    obj = tmp_path / "forms.o"
    subprocess.run([shutil.which("arm-none-eabi-as"), "-mcpu=cortex-m7", "-mfpu=fpv5-d16",
                    "-mfloat-abi=hard", "-mthumb", str(src), "-o", str(obj)], check=True)
    assert assert_same_decoding(obj) > 300
    from lab.mcu.disasm import disassemble
    from lab.mcu.elf import Elf
    insns = disassemble(obj)
    assert "unknown" not in {i.klass for i in insns.values()}
    # the literal word after the code is marked $d: left out of the code, never decoded
    (code,) = Elf(obj).code_ranges()
    assert b"\x78\x56\x34\x12" not in code.data[-4:]
    assert max(a + i.size for a, i in insns.items()) <= code.address + len(code.data)
