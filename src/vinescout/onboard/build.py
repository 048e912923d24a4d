"""Builds of the C planner in ``onboard/``: native (a shared library for ctypes, and the
vector runner under the sanitizers) and cross-compiled for the Cortex-M4F.

Why ctypes on a library built at first use, not a compiled extension or cffi: the C code
is freestanding and its interface is a handful of plain functions over fixed-layout
records, so ctypes needs no binding code; building at first use with the machine's C
compiler (``cc``/``gcc``) adds no build step to ``pip install -e`` (the package stays
pure Python) and rebuilds by itself when a source changes, since the cache key is the
sha256 of the sources, flags and compiler. The build lands in a per-user cache folder
(``$VINESCOUT_CACHE`` or ``~/.cache/vinescout``), renamed into place atomically, so
parallel test processes never load a half-written file.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from vinescout.errors import VinescoutError


class OnboardBuildError(VinescoutError):
    """The C planner could not be built or run (missing compiler, emulator or sources)."""


LIB_SOURCES = ("src/vs_onboard.c", "src/vs_tables.c")
"""The planner itself: what a Crazyflie app compiles."""
HARNESS_SOURCES = ("harness/vs_records.c",)
HEADERS = ("include/vs_onboard.h", "src/vs_tables.h", "harness/vs_records.h")

COMMON_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Iinclude", "-Isrc", "-Iharness")
"""``-ffp-contract=off``: a fused multiply-add rounds once where the reference rounds
twice; the Cortex-M4F has one, so GCC would otherwise use it."""
ARM_FLAGS = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
             "-ffunction-sections", "-fdata-sections")
SANITIZE_FLAGS = ("-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
                  "-fno-sanitize-recover=all")

RAM_BUDGET_BYTES = 16 * 1024
"""The RAM a Crazyflie app may reasonably take (the STM32F405 has 192 KB, most of it the
firmware's): the planner's static buffers and its worst-case stack together."""


def onboard_dir() -> Path:
    """The ``onboard/`` folder of this checkout."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        d = parent / "onboard"
        if (d / "include" / "vs_onboard.h").is_file():
            return d
    raise OnboardBuildError("the C sources (onboard/) are not part of this install; use a checkout of the "
                            "repository (pip install -e .)")


def cache_dir() -> Path:
    root = os.environ.get("VINESCOUT_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "vinescout")
    return Path(root) / "onboard"


def _tool(*names: str) -> str:
    for n in names:
        p = shutil.which(n)
        if p:
            return p
    raise OnboardBuildError(f"no {' or '.join(names)} on PATH (Debian: apt-get install "
                            + ("gcc" if names[0] in ("cc", "gcc") else {"arm-none-eabi-gcc": "gcc-arm-none-eabi libnewlib-arm-none-eabi", "qemu-system-arm": "qemu-system-arm"}.get(names[0], names[0]))
                            + ")")


def _key(compiler: str, flags: tuple[str, ...], sources: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    src = onboard_dir()
    ver = subprocess.run([compiler, "--version"], capture_output=True, text=True).stdout
    for part in (ver, *flags, *sources):
        h.update(part.encode() + b"\0")
    for rel in (*sources, *HEADERS):
        h.update((src / rel).read_bytes())
    return h.hexdigest()[:16]


def _compile(compiler: str, flags: tuple[str, ...], sources: tuple[str, ...], name: str,
             extra_files: tuple[str, ...] = ()) -> Path:
    """``compiler flags sources -o cache/<key>/name``, once per key."""
    key = _key(compiler, flags, sources + extra_files)
    out = cache_dir() / key / name
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        tmp_out = Path(tmp) / name
        cmd = [compiler, *flags, *sources, "-o", str(tmp_out)]
        r = subprocess.run(cmd, cwd=onboard_dir(), capture_output=True, text=True)
        if r.returncode != 0:
            raise OnboardBuildError(f"building {name} failed ({' '.join(cmd)}):\n{r.stderr.strip()}")
        for extra in Path(tmp).iterdir():  # .su stack-usage files and the like come along
            if extra != tmp_out:
                os.replace(extra, out.parent / extra.name)
        os.replace(tmp_out, out)
    return out


def native_library_path() -> Path:
    cc = _tool("cc", "gcc")
    return _compile(cc, (*COMMON_FLAGS, "-fPIC", "-shared"), LIB_SOURCES + HARNESS_SOURCES, "libvsonboard.so")


@lru_cache(maxsize=1)
def native_library() -> ctypes.CDLL:
    """The planner as a native shared library (built on first use), with typed entry points."""
    lib = ctypes.CDLL(str(native_library_path()))
    lib.vs_run_record.restype = ctypes.c_int
    lib.vs_run_record.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_void_p]
    for f in ("vs_rec_in_size", "vs_rec_out_size", "vs_work_size", "vs_plan_size"):
        getattr(lib, f).restype = ctypes.c_uint32
        getattr(lib, f).argtypes = []
    lib.vs_atan2f.restype = ctypes.c_float
    lib.vs_atan2f.argtypes = [ctypes.c_float, ctypes.c_float]
    return lib


def native_runner(*, sanitize: bool = True) -> Path:
    """``run_vectors`` for this machine, with AddressSanitizer and UBSan by default."""
    cc = _tool("cc", "gcc")
    flags = (*COMMON_FLAGS, *SANITIZE_FLAGS) if sanitize else COMMON_FLAGS
    return _compile(cc, flags, LIB_SOURCES + HARNESS_SOURCES + ("harness/run_vectors.c",),
                    "run_vectors" + ("_asan" if sanitize else ""))


def native_bad_input_test() -> Path:
    """The C test of bad input (error codes), with the sanitizers."""
    cc = _tool("cc", "gcc")
    return _compile(cc, (*COMMON_FLAGS, *SANITIZE_FLAGS), LIB_SOURCES + ("harness/test_bad_input.c",),
                    "test_bad_input")


# ------------------------------------------------------------------ Cortex-M4F


@dataclass(frozen=True)
class ArmBuild:
    elf: Path
    flash_bytes: int
    """The planner's code and tables (text + rodata of its objects)."""
    ram_bytes: int
    """``sizeof(vs_work_t) + sizeof(vs_plan_t)``: the static RAM an app gives it."""
    stack_bytes: int
    """A bound on the planner's worst-case stack: the sum of the frames of all its
    functions (``-fstack-usage``, every one static). The code has no recursion, so no call
    chain holds a function twice; the compiler's clones (``.part``, ``.constprop``) are
    counted as functions of their own."""
    stack_by_function: dict[str, int]

    @property
    def total_ram_bytes(self) -> int:
        return self.ram_bytes + self.stack_bytes


def arm_build(defines: tuple[str, ...] = ()) -> ArmBuild:
    """``run_vectors.elf`` for the STM32F405 (semihosting I/O, SysTick timing), and the
    planner's flash, RAM and stack from the same compiler flags. ``defines``: extra
    ``-D`` options (e.g. ``("VS_HEAP_D=4",)``)."""
    gcc = _tool("arm-none-eabi-gcc")
    size = _tool("arm-none-eabi-size")
    flags = (*COMMON_FLAGS, *ARM_FLAGS, *(f"-D{d}" for d in defines), "-DVS_MCU", "-fstack-usage", "-nostartfiles", "--specs=rdimon.specs",
             "-Tmcu/stm32f405.ld", "-Wl,--gc-sections")
    elf = _compile(gcc, flags, LIB_SOURCES + HARNESS_SOURCES + ("harness/run_vectors.c", "mcu/startup.c"),
                   "run_vectors.elf", extra_files=("mcu/stm32f405.ld",))
    usage: dict[str, int] = {}
    for su in elf.parent.glob("*.su"):
        if not su.name.startswith(("run_vectors.elf-vs_onboard", "vs_onboard")):
            continue
        for line in su.read_text().splitlines():
            m = re.match(r"\S+:\d+:\d+:(\S+)\s+(\d+)\s+(\S+)", line)
            if m:
                if m.group(3) != "static":
                    raise OnboardBuildError(f"{m.group(1)} has {m.group(3)} stack usage: no bound")
                usage[m.group(1)] = int(m.group(2))
    if "vs_search" not in usage:
        raise OnboardBuildError(f"no stack usage for the planner next to {elf}")
    objs = elf.parent / "objs"
    flash = _object_size(gcc, size, flags, objs)
    ram = _arm_sizeof(gcc, cflags_of(flags))
    return ArmBuild(elf, flash, ram, sum(usage.values()), usage)


def cflags_of(flags: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f for f in flags if not f.startswith(("-T", "-Wl", "--specs", "-nostartfiles")))


def _arm_sizeof(gcc: str, cflags: tuple[str, ...]) -> int:
    """sizeof(vs_work_t) + sizeof(vs_plan_t) as the cross-compiler lays them out (read
    from the size of two objects of those types in a probe object)."""
    probe = '#include "vs_onboard.h"\nvs_work_t vs_probe_work;\nvs_plan_t vs_probe_plan;\n'
    with tempfile.TemporaryDirectory() as tmp:
        c, o = Path(tmp) / "probe.c", Path(tmp) / "probe.o"
        c.write_text(probe)
        r = subprocess.run([gcc, *cflags, "-fno-common", "-c", str(c), "-o", str(o)], cwd=onboard_dir(),
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise OnboardBuildError(r.stderr)
        out = subprocess.run([_tool("arm-none-eabi-size"), str(o)], capture_output=True, text=True,
                             check=True).stdout.splitlines()[1]
        return int(out.split()[2])  # .bss


def _object_size(gcc: str, size: str, flags: tuple[str, ...], objs: Path) -> int:
    """text + data of the planner's two objects, compiled as the app would (-c)."""
    objs.mkdir(exist_ok=True)
    total = 0
    cflags = cflags_of(flags)
    for src in LIB_SOURCES:
        o = objs / (Path(src).stem + ".o")
        if not o.exists():
            r = subprocess.run([gcc, *cflags, "-c", src, "-o", str(o)], cwd=onboard_dir(), capture_output=True,
                               text=True)
            if r.returncode != 0:
                raise OnboardBuildError(r.stderr)
        out = subprocess.run([size, str(o)], capture_output=True, text=True, check=True).stdout.splitlines()[1]
        text, data, bss = (int(v) for v in out.split()[:3])
        if bss:
            raise OnboardBuildError(f"{src} has {bss} bytes of .bss: the planner must keep no static state")
        total += text + data
    return total


def run_qemu(elf: Path, vectors: Path, results: Path, first: int = 0, count: int = -1,
             timeout_s: float = 600.0) -> None:
    """Run ``elf`` on QEMU's netduinoplus2 (an STM32F405) with ``-icount shift=0`` (one
    instruction per virtual nanosecond: SysTick ticks / 0.168 = instructions) over the
    records ``[first, first + count)`` of ``vectors``; results go to ``results``."""
    qemu = _tool("qemu-system-arm")
    vectors, results = Path(vectors).resolve(), Path(results).resolve()
    args = f"vectors.bin results.bin {first} {count}"
    with tempfile.TemporaryDirectory() as tmp:
        os.symlink(vectors, Path(tmp) / "vectors.bin")
        cmd = [qemu, "-machine", "netduinoplus2", "-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native", "-icount", "shift=0",
               "-kernel", str(elf), "-append", args]
        try:
            r = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise OnboardBuildError(f"QEMU ran past {timeout_s:g} s") from None
        if r.returncode != 0 or not (Path(tmp) / "results.bin").exists():
            raise OnboardBuildError(f"QEMU failed (exit {r.returncode}): {(r.stderr or r.stdout).strip()[-2000:]}")
        shutil.move(str(Path(tmp) / "results.bin"), results)
