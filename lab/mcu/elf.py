"""Just enough ELF32 (little-endian ARM) reading for the harness: loadable
segments and the function symbols.  No third-party dependency."""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

PT_LOAD = 1
SHT_SYMTAB = 2
STT_NOTYPE = 0
STT_FUNC = 2
STT_OBJECT = 1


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


class Elf:
    """An ARM ELF32 executable: ``segments`` and ``symbols`` (name -> Symbol)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        raw = self.path.read_bytes()
        if raw[:4] != b"\x7fELF" or raw[4] != 1 or raw[5] != 1:
            raise ValueError(f"{path}: not a little-endian ELF32 file")
        (self.entry, phoff, shoff, phentsize, phnum, shentsize, shnum) = (
            struct.unpack_from("<I", raw, 24)[0], *struct.unpack_from("<II", raw, 28),
            *struct.unpack_from("<HH", raw, 42), *struct.unpack_from("<HH", raw, 46))
        self.segments: list[Segment] = []
        for i in range(phnum):
            p_type, p_offset, p_vaddr, p_paddr, p_filesz, p_memsz = struct.unpack_from(
                "<IIIIII", raw, phoff + i * phentsize)
            if p_type == PT_LOAD and p_memsz:
                self.segments.append(Segment(p_vaddr, p_paddr, raw[p_offset:p_offset + p_filesz], p_memsz))
        sections = [struct.unpack_from("<IIIIIIIIII", raw, shoff + i * shentsize) for i in range(shnum)]
        self.symbols: dict[str, Symbol] = {}
        for sh in sections:
            if sh[1] != SHT_SYMTAB:
                continue
            str_sh = sections[sh[6]]
            strtab = raw[str_sh[4]:str_sh[4] + str_sh[5]]
            for off in range(sh[4], sh[4] + sh[5], 16):
                st_name, st_value, st_size, st_info, _other, _shndx = struct.unpack_from("<IIIBBH", raw, off)
                name = strtab[st_name:strtab.index(b"\0", st_name)].decode()
                if name and not name.startswith("$") and (st_info & 0xF) in (STT_NOTYPE, STT_FUNC, STT_OBJECT):
                    self.symbols[name] = Symbol(name, st_value, st_size, st_info & 0xF)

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
