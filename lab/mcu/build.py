"""Cross-build of the control kernels for a target, and a host build of the same C.

Both builds link the kernel sources with a small *shim* of ours that gives every
kernel set one ABI, so the emulator and ctypes drive them the same way:

    uint32_t shim_info(uint32_t what);   0: state bytes, 1: words in, 2: words out
    void     shim_init(void);            reset the (static) state to its defaults
    void    *shim_state(void);           the state struct, for byte comparison
    void     shim_tick(const void *in, void *out);   marshal, call the tick, unmarshal

Builds are cached by a hash of every input (sources, flags, compiler version) in
``$PRUNEFC_MCU_CACHE`` (default ``~/.cache/lab/mcu``), built in a temporary
directory and renamed into place, so concurrent test sessions do not collide.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from .targets import Target

RUNTIME = Path(__file__).resolve().parent / "runtime"
INSTALL_HINT = ("install the Arm GNU toolchain: `apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi` "
                "(Debian/Ubuntu) or the Arm GNU Toolchain from developer.arm.com")
#: flags every build shares with the host build (model-notes: bit-exactness needs -ffp-contract=off)
COMMON_CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno")
CROSS_CFLAGS = ("-ffunction-sections", "-fdata-sections", "-fno-common", "-fstack-usage",
                "-Wall", "-Wdouble-promotion", "-Wfloat-conversion")

#: bump when the build recipe (link flags, layout) changes, to invalidate caches
BUILD_RECIPE = "2"
#: the shim ABI: kept through --gc-sections, called by the emulator and by ctypes
SHIM_SYMBOLS = ("shim_info", "shim_init", "shim_state", "shim_tick")


class ToolchainMissing(RuntimeError):
    """arm-none-eabi-gcc (or a companion tool) is not on PATH."""


class BuildError(RuntimeError):
    """The kernels do not compile or link for a target."""


@dataclass(frozen=True)
class KernelSet:
    """Which C is built and which function is the control tick."""

    name: str
    sources: tuple[Path, ...]
    shim: Path | None              # None: the shim functions live in the sources
    include_dirs: tuple[Path, ...]
    tick: str                      # symbol whose inclusive cost is "the tick"
    word: str                      # "f" (float32) or "i" (int32) in/out words
    extra_sources: tuple[Path, ...] = ()   # cross build only (assembly probes)
    roots: tuple[str, ...] = ()            # extra symbols kept by --gc-sections
    support_sources: tuple[Path, ...] = ()  # linked (init-time helpers) but not checked as kernels


def cext_dir() -> Path:
    """The cext package directory (sources are package data)."""
    spec = importlib.util.find_spec("cext")
    if spec is not None and spec.submodule_search_locations:
        return Path(list(spec.submodule_search_locations)[0])
    return Path(__file__).resolve().parents[2] / "cext"


def kernel_set(name: str) -> KernelSet:
    """The kernel sets the harness knows: ``float32``, ``fixed`` (cext) and the harness's
    own stand-ins ``selftest`` (float) and ``selftest_q`` (Q16.16); ``pid`` and ``lqr`` the
    baselines' float32 ticks (cext/include/pfc_base.h); ``estimator`` is the
    onboard state estimator (cext's est_*.c and the trig.c it calls, float32 C: hardware
    float on an FPU target, software float on an FPU-less one)."""
    if name == "selftest":
        return KernelSet("selftest", (RUNTIME / "selftest.c",), None, (), "st_tick", "f",
                         (RUNTIME / "probe.S",), ("cnt_probe", "cnt_probe_fp", "cnt_probe_overlap", "cnt_probe_agu"))
    if name == "selftest_q":
        return KernelSet("selftest_q", (RUNTIME / "selftest_q.c",), None, (), "stq_tick", "i",
                         (), ("stq_fhan", "stq_fal_half", "stq_sqrt"))
    src = cext_dir() / "src"
    inc = (cext_dir() / "include",)
    all_c = sorted(src.glob("*.c"))
    fixed = [p for p in all_c if p.stem.endswith("_q")]
    if name == "float32":
        # the leaf kernels and map builders are kept so the harness can call them directly
        return KernelSet("float32", tuple(p for p in all_c if p not in fixed),
                         RUNTIME / "shim_float.c", inc, "pfc_tick", "f",
                         roots=("pfc_fhan", "pfc_fhan_branch", "pfc_fal_half", "pfc_fal_quarter",
                                "pfc_alloc_saturate", "pfc_wrench_map", "pfc_alloc_invert"))
    if name == "estimator":
        # pfc_est_step is the tick; the roots are the shim's extras and the functions the
        # harness calls directly to force their worst paths (lab/mcu/estimator.py)
        return KernelSet("estimator", tuple(sorted(src.glob("est_*.c"))) + (src / "trig.c",),
                         RUNTIME / "shim_est.c", inc, "pfc_est_step", "f",
                         roots=("shim_est_type", "shim_params", "shim_est_ptr", "pfc_est_ekf_condition",
                                "pfc_atan2f", "pfc_sincosf", "pfc_wrap_pi"))
    if name in ("pid", "lqr"):
        # the comparison's baselines as float32 kernels (cext/include/pfc_base.h): their tick,
        # the ADRC tick's allocation, Euler angles and eq. 30 they share, trig.c; the
        # parameters (LQR gains solved on the host) are written through shim_params by
        # lab.mcu.baselines; the roots are the leaves it calls directly for the worst path
        return KernelSet(name, (src / "base_common.c", src / f"base_{name}.c", src / "alloc.c",
                                src / "virtual.c", src / "trig.c"),
                         RUNTIME / f"shim_{name}.c", inc, f"pfc_{name}_tick", "f",
                         roots=("shim_params", "pfc_atan2f", "pfc_asinf", "pfc_sincosf", "pfc_wrap_pi",
                                "pfc_alloc_saturate", "pfc_wrench_map", "pfc_alloc_invert"))
    if name == "fixed":
        # the float sources (qconv.c's parameter/IO conversion, tick.c's paper preset and
        # what they call) are support code: linked for init only (--gc-sections drops the
        # rest), not part of the checked kernel objects; the tick must never enter them
        support = tuple(p for p in all_c if p not in fixed)
        return KernelSet("fixed", tuple(fixed), RUNTIME / "shim_fixed.c", inc, "pfc_tick_q", "i",
                         roots=("pfc_fhan_q", "pfc_fal_half_q", "pfc_fal_quarter_q",
                                "pfc_alloc_saturate_q", "shim_q_arg"),
                         support_sources=support)
    raise KeyError(f"unknown kernel set '{name}' (selftest, selftest_q, float32, fixed, pid, lqr, estimator)")


def tool(name: str) -> str:
    """Path of an arm-none-eabi tool, or ToolchainMissing with the install hint."""
    path = shutil.which(f"arm-none-eabi-{name}")
    if path is None:
        raise ToolchainMissing(f"arm-none-eabi-{name} not found; {INSTALL_HINT}")
    return path


def _cache_root() -> Path:
    root = os.environ.get("PRUNEFC_MCU_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "prunefc", "mcu")
    return Path(root)


def _digest(parts: list[bytes | str]) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else p.encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _run(cmd: list[str], cwd: Path) -> str:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
    return proc.stderr


def _headers(kset: KernelSet) -> list[Path]:
    """Every header a build can include: the include directories' and the shim's own directory's
    (runtime/shim_words.h), so that a change to any of them changes the cache key."""
    dirs = list(kset.include_dirs) + ([kset.shim.parent] if kset.shim else [])
    return sorted({h for d in dirs for h in d.glob("*.h")})


@dataclass
class CrossBuild:
    """A linked image for one target: ELF, map file, per-object stack usage."""

    target: Target
    kset: KernelSet
    directory: Path
    elf: Path
    map_file: Path
    kernel_objects: list[Path]
    warnings: str
    stack_usage: dict[str, int] = field(default_factory=dict)   # function -> bytes (-fstack-usage)


def _sources(kset: KernelSet) -> list[Path]:
    """Kernel sources first (their objects are the checked ones), then the rest."""
    return (list(kset.sources) + ([kset.shim] if kset.shim else []) + list(kset.support_sources)
            + list(kset.extra_sources))


def cross_build(target: Target, kset: KernelSet) -> CrossBuild:
    """Compile and link ``kset`` for ``target`` (cached)."""
    if not kset.sources:
        raise BuildError(f"kernel set '{kset.name}' has no C sources yet")
    gcc = tool("gcc")
    version = subprocess.run([gcc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    cflags = list(target.cflags) + list(COMMON_CFLAGS) + list(CROSS_CFLAGS) + [f"-I{d}" for d in kset.include_dirs]
    ld_text = (RUNTIME / "link.ld.in").read_text()
    for key, value in (("FLASH_ORIGIN", target.flash_origin), ("FLASH_BYTES", target.flash_bytes),
                       ("RAM_ORIGIN", target.ram_origin), ("RAM_BYTES", target.ram_bytes)):
        ld_text = ld_text.replace(f"@{key}@", hex(value))
    inputs = _sources(kset) + [RUNTIME / "startup.c"] + _headers(kset)
    key = _digest([BUILD_RECIPE, version, " ".join(cflags), ld_text, target.name, kset.name, *kset.roots]
                  + [p.name.encode() + b"\n" + p.read_bytes() for p in inputs])
    final = _cache_root() / f"{target.name}-{kset.name}-{key}"
    if not (final / "image.elf").exists():
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=final.parent))
        (tmp / "link.ld").write_text(ld_text)
        objs = []
        warnings = []
        try:
            for i, src in enumerate(_sources(kset) + [RUNTIME / "startup.c"]):
                obj = tmp / f"{i:02d}_{src.stem}.o"
                warnings.append(_run([gcc, *cflags, "-c", str(src), "-o", str(obj)], tmp))
                objs.append(obj)
            _run([gcc, *target.cflags, "-nostartfiles", "--specs=nano.specs", "-T", "link.ld",
                  "-Wl,--gc-sections", "-Wl,-Map=image.map",
                  *(f"-Wl,-u,{sym}" for sym in SHIM_SYMBOLS + kset.roots),
                  *map(str, objs), "-lm", "-lc", "-lgcc", "-o", "image.elf"], tmp)
        except BuildError:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        (tmp / "warnings.txt").write_text("".join(warnings))
        try:
            tmp.rename(final)
        except OSError:            # another session built it first
            shutil.rmtree(tmp, ignore_errors=True)
    n_kernel = len(kset.sources)
    objs = sorted(final.glob("*.o"))
    return CrossBuild(target, kset, final, final / "image.elf", final / "image.map", objs[:n_kernel],
                      (final / "warnings.txt").read_text(), _stack_usage(final))


def _stack_usage(directory: Path) -> dict[str, int]:
    """Parse gcc's ``.su`` files: function -> frame bytes."""
    usage: dict[str, int] = {}
    for su in directory.glob("*.su"):
        for line in su.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 2:
                usage[parts[0].rsplit(":", 1)[-1]] = int(parts[1])
    return usage


_MAP_LINE = re.compile(r"^\s+(\.(?:text|rodata|data|bss)[^\s]*)?\s*(0x[0-9a-f]+)\s+(0x[0-9a-f]+)\s+(\S+\.o)\s*$")


def section_sizes(map_file: Path) -> list[tuple[str, int, str]]:
    """Input sections kept in the image: (section name, bytes, object file name)."""
    out = []
    pending = None
    text = map_file.read_text()
    text = text[text.find("Linker script and memory map"):]
    for line in text.splitlines():
        stripped = line.strip()
        if re.match(r"^\.(text|rodata|data|bss)\S*$", stripped):
            pending = stripped           # long names wrap onto the next line
            continue
        m = _MAP_LINE.match(line)
        if m:
            name = m.group(1) or pending
            pending = None
            if name and int(m.group(3), 16):
                out.append((name, int(m.group(3), 16), Path(m.group(4)).name))
        else:
            pending = None
    return out


def host_build(kset: KernelSet) -> Path:
    """Build the same kernel sources (and shim) for the host as a shared library (cached)."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise BuildError("no host C compiler (cc/gcc) found")
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    srcs = list(kset.sources) + ([kset.shim] if kset.shim else []) + list(kset.support_sources)
    cflags = list(COMMON_CFLAGS) + ["-fPIC", "-shared"] + [f"-I{d}" for d in kset.include_dirs]
    key = _digest([BUILD_RECIPE, version, " ".join(cflags), kset.name]
                  + [p.name.encode() + b"\n" + p.read_bytes() for p in srcs + _headers(kset)])
    final = _cache_root() / f"host-{kset.name}-{key}.so"
    if not final.exists():
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".host-", suffix=".so", dir=final.parent)
        os.close(fd)
        _run([cc, *cflags, *map(str, srcs), "-lm", "-o", tmp], final.parent)
        os.replace(tmp, final)
    return final
