"""Decode the Thumb-2 code of an ELF image or object with capstone into :class:`~lab.mcu.isa.Insn`.

Capstone (Thumb, M-class; it decodes the FPv4/FPv5 VFP instructions too) is given each
code range the mapping symbols mark (:meth:`lab.mcu.elf.Elf.code_ranges`), so literal
pools are never decoded as instructions, and it keeps the IT-block state from one
instruction to the next inside a range, so instructions in an IT block print with their
condition (``movgt``, ``bxle``, ``popne``) as :func:`lab.mcu.isa.classify` expects.

Capstone prints the UAL preferred aliases where GNU objdump prints the base encoding
(``push.w``/``pop.w`` for ``stmdb``/``ldmia.w sp!``, ``ldm``/``stm`` for ``ldmia``/
``stmia``, ``lsl.w rd, rm, #n`` for ``mov.w rd, rm, lsl #n``, ``rsbs rd, rm, #0`` for
``negs``); each pair is in the same class with the same operands that matter, so no
rewriting is needed.  tests/lab/mcu/test_disasm.py decodes every built image both ways
and asserts identical classes and timing facts for every instruction.
"""
from __future__ import annotations

from pathlib import Path

from .deps import require
from .elf import Elf
from .isa import Insn, make_insn

_DECODER = None


def _decoder():
    """One capstone handle (creating one costs more than decoding a whole image)."""
    global _DECODER
    if _DECODER is None:
        cs = require("capstone")
        md = cs.Cs(cs.CS_ARCH_ARM, cs.CS_MODE_THUMB | cs.CS_MODE_MCLASS)
        # r9-r12 as r-numbers rather than sb/sl/fp/ip (isa canonicalises either way)
        md.syntax = cs.CS_OPT_SYNTAX_NOREGNAME
        _DECODER = md
    return _DECODER


def decode_range(data: bytes, address: int) -> dict[int, Insn]:
    """Decode one run of Thumb code.  Capstone stops at bytes it cannot decode; those
    are skipped a halfword at a time (an executed one then has no Insn, and the counter
    says so) and decoding goes on after them."""
    md = _decoder()
    out: dict[int, Insn] = {}
    offset = 0
    while offset < len(data):
        end = offset
        for addr, size, mnemonic, op_str in md.disasm_lite(data[offset:], address + offset):
            out[addr] = make_insn(addr, size, mnemonic, op_str)
            end = addr - address + size
        offset = end if end > offset else offset + 2
    return out


def disassemble_sections(path: str | Path) -> dict[str, dict[int, Insn]]:
    """Every executable section's instructions, {section: {address: Insn}}.  For an
    object file, whose sections all start at 0, this is the form to use."""
    out: dict[str, dict[int, Insn]] = {}
    for rng in Elf(path).code_ranges():
        out.setdefault(rng.section, {}).update(decode_range(rng.data, rng.address))
    return out


def disassemble(path: str | Path) -> dict[int, Insn]:
    """All instructions of a linked image, {address: Insn}."""
    out: dict[int, Insn] = {}
    for insns in disassemble_sections(path).values():
        out.update(insns)
    return out
