"""What the harness reads from an ARM ELF file (linked image or kernel object), with
pyelftools: loadable segments, symbols, and the Thumb code that the mapping symbols mark."""
from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

from .deps import require

STT_NOTYPE = 0
STT_OBJECT = 1
STT_FUNC = 2
_KINDS = {"STT_NOTYPE": STT_NOTYPE, "STT_OBJECT": STT_OBJECT, "STT_FUNC": STT_FUNC}
_SHF_EXECINSTR = 0x4


@dataclass(frozen=True)
class Segment:
    vaddr: int
    paddr: int         # load address (flash for .data; equal to vaddr otherwise)
    data: bytes        # file contents (filesz bytes)
    memsz: int         # >= len(data); the rest is zero-filled (.bss)


@dataclass(frozen=True)
class Symbol:
    name: str
    value: int         # Thumb functions have bit 0 set; see .start
    size: int
    kind: int          # STT_FUNC, STT_OBJECT, ...

    @property
    def start(self) -> int:
        return self.value & ~1


@dataclass(frozen=True)
class CodeRange:
    """A run of Thumb instructions in an executable section, between mapping symbols."""

    section: str
    address: int       # of the first byte (section-relative in an object file)
    data: bytes


def _is_mapping(name: str, kind: str) -> bool:
    """ARM ELF mapping symbols: ``$t`` (Thumb), ``$a`` (ARM), ``$d`` (data), maybe ``$t.N``."""
    return name[:1] == "$" and (len(name) == 2 or name[2:3] == ".") and name[1:2] == kind


class Elf:
    """An ARM ELF32 file: ``segments``, ``symbols`` (name -> Symbol), the names an object
    leaves ``undefined`` and those it ``defined``, and its Thumb :meth:`code_ranges`."""

    def __init__(self, path: str | Path):
        elffile = require("elftools.elf.elffile")
        self.path = Path(path)
        # read into memory: pyelftools reads lazily from the stream it is given
        elf = elffile.ELFFile(io.BytesIO(self.path.read_bytes()))
        if elf.elfclass != 32 or not elf.little_endian or elf["e_machine"] != "EM_ARM":
            raise ValueError(f"{path}: not a little-endian ARM ELF32 file")
        self.entry: int = elf["e_entry"]
        self.relocatable = elf["e_type"] == "ET_REL"
        self.segments: list[Segment] = [
            Segment(seg["p_vaddr"], seg["p_paddr"], seg.data(), seg["p_memsz"])
            for seg in elf.iter_segments() if seg["p_type"] == "PT_LOAD" and seg["p_memsz"]]
        self.symbols: dict[str, Symbol] = {}
        self.undefined: list[str] = []       # as `nm` lists them ("U"): strong references, by name
        self.defined: set[str] = set()       # every other symbol `nm` lists
        self._mapping: dict[int, list[tuple[int, str]]] = {}    # section index -> [(value, t|a|d)]
        for symtab in elf.iter_sections():
            if symtab["sh_type"] != "SHT_SYMTAB":
                continue
            for sym in symtab.iter_symbols():
                name, kind, shndx = sym.name, sym["st_info"]["type"], sym["st_shndx"]
                if name.startswith("$"):
                    if isinstance(shndx, int) and any(_is_mapping(name, k) for k in "tad"):
                        self._mapping.setdefault(shndx, []).append((sym["st_value"], name[1]))
                    continue
                if not name or kind in ("STT_SECTION", "STT_FILE"):
                    continue
                if shndx == "SHN_UNDEF":
                    if sym["st_info"]["bind"] != "STB_WEAK":     # nm prints weak ones as "w"
                        self.undefined.append(name)
                else:
                    self.defined.add(name)
                if kind in _KINDS:
                    # a later symbol of the same name wins, as it always has here
                    self.symbols[name] = Symbol(name, sym["st_value"], sym["st_size"], _KINDS[kind])
        self.undefined.sort()
        self._sections = [(i, s.name, s["sh_addr"], s.data()) for i, s in enumerate(elf.iter_sections())
                          if s["sh_type"] == "SHT_PROGBITS" and s["sh_flags"] & _SHF_EXECINSTR]

    def functions(self) -> list[Symbol]:
        """Function symbols sorted by address."""
        return sorted((s for s in self.symbols.values() if s.kind == STT_FUNC and s.size),
                      key=lambda s: s.start)

    def address(self, name: str) -> int:
        """Address of a symbol (functions with the Thumb bit set, ready to call)."""
        try:
            return self.symbols[name].value
        except KeyError:
            raise KeyError(f"{self.path.name}: no symbol '{name}'") from None

    def code_ranges(self) -> list[CodeRange]:
        """The Thumb code of every executable section, literal pools (``$d``) left out.

        A section without mapping symbols is taken as Thumb throughout (M-profile cores
        execute nothing else); ``$a`` (ARM) ranges cannot run on them and are skipped."""
        out = []
        for index, name, addr, data in self._sections:
            # symbol values are section offsets in an object, addresses in an image
            base = 0 if self.relocatable else addr
            marks = sorted({(value - base, kind) for value, kind in self._mapping.get(index, [])})
            if not marks:
                marks = [(0, "t")]
            ends = [off for off, _ in marks[1:]] + [len(data)]
            for (start, kind), end in zip(marks, ends):
                if kind == "t" and end > start:
                    out.append(CodeRange(name, addr + start, data[start:end]))
        return out
