"""Where a Monte Carlo sweep's compute goes, function by function, compiled code included.

    python benchmarks/profile_kernels.py [--seconds 8] [--top 30]

Linux only; needs ``perf`` (``linux-tools``) and ``kernel.perf_event_paranoid <= 2``.

A child process runs chunks of W2 (``examples/monte-carlo-1000.toml``, 50 runs a chunk)
in a loop, in one process (no pool, no chunk files), and ``perf record`` samples it once it
is warm. perf cannot name numba's machine code by itself: the child compiles its kernels
afresh (into a temporary kernel cache, so numba keeps each library's object code) and writes
``/tmp/perf-<pid>.map``, perf's map of JIT code, from the symbol tables of those objects.
Functions numba inlined (``inline="always"``, and what LLVM chose to inline) count in their
caller. The report groups the samples by function, then by where they run: the compiled
engine, glibc's vector maths (libmvec), libm, numpy, the interpreter, the kernel.

The map is read from numba's internals (``CodeLibrary._get_compiled_object`` and its
execution engine), which no numba API promises: a development aid, not part of encircle.
"""

from __future__ import annotations

import argparse
import collections
import gc
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "examples" / "monte-carlo-1000.toml"


def _elf_functions(obj: bytes):
    """``(name, section, offset, size)`` of every function symbol of an ELF64 object."""
    shoff = struct.unpack_from("<Q", obj, 0x28)[0]
    shentsize, shnum = struct.unpack_from("<HH", obj, 0x3A)
    secs = [struct.unpack_from("<IIQQQQIIQQ", obj, shoff + i * shentsize) for i in range(shnum)]
    for _, typ, _, _, offset, size, link, _, _, entsize in secs:
        if typ != 2:  # SHT_SYMTAB
            continue
        strtab = secs[link][4]
        for k in range(size // entsize):
            name, info, _, shndx, value, fsize = struct.unpack_from("<IBBHQQ", obj,
                                                                    offset + k * entsize)
            if info & 0xF == 2 and fsize > 0:  # STT_FUNC
                end = obj.index(b"\0", strtab + name)
                yield obj[strtab + name:end].decode(), shndx, value, fsize


def _short(mangled: str) -> str:
    """``module.function`` of a numba symbol (``_ZN<len><name>...``)."""
    if not mangled.startswith("_ZN"):
        return mangled
    s, parts = mangled[3:], []
    while s[:1].isdigit():
        digits = ""
        while s[:1].isdigit():
            digits, s = digits + s[0], s[1:]
        parts.append(s[:int(digits)])
        s = s[int(digits):]
    return ".".join(parts[-2:]) or mangled


def write_perf_map() -> int:
    """perf's map of this process's numba code; returns the number of functions."""
    from numba.core.ccallback import CFunc
    from numba.core.registry import CPUDispatcher

    libs = {}
    for o in gc.get_objects():
        if isinstance(o, CPUDispatcher):
            for cres in o.overloads.values():
                libs[id(cres.library)] = cres.library
        elif isinstance(o, CFunc):
            libs[id(o._library)] = o._library
    lines = []
    for lib in libs.values():
        try:
            obj = lib._get_compiled_object()
        except RuntimeError:  # loaded from a cache: no object kept
            continue
        ee = lib._codegen._engine._ee
        funcs = list(_elf_functions(obj))
        # each section's load address: the most common (address - offset) of its symbols
        bases = collections.Counter((sec, ee.get_function_address(name) - off)
                                    for name, sec, off, _ in funcs if ee.get_function_address(name))
        base = {}
        for (sec, b), _ in bases.most_common():
            base.setdefault(sec, b)
        lines += [f"{base[sec] + off:x} {size:x} {_short(name)}\n"
                  for name, sec, off, size in funcs if sec in base]
    Path(f"/tmp/perf-{os.getpid()}.map").write_text("".join(lines))
    return len(lines)


def child(seconds: float):
    from encircle.studies import sweep

    sw = sweep.load_sweep(SWEEP)
    sweep.compute_chunk(sw.definition, list(range(50)), False, False, sw.hash)  # compile
    print("functions", write_perf_map(), flush=True)
    print("ready", flush=True)
    t0, c, runs = time.perf_counter(), 1, 0
    while time.perf_counter() - t0 < seconds:
        sweep.compute_chunk(sw.definition, list(range(50 * c, 50 * c + 50)), False, False, sw.hash)
        c, runs = c % 19 + 1, runs + 50
    print(f"per run {(time.perf_counter() - t0) / runs * 1e3:.2f} ms ({runs} runs)", flush=True)


_WHERE = (("libmvec", "libmvec (vector pow, exp)"), ("libm.", "libm (sin, cos, hypot)"),
          ("_multiarray_umath", "numpy"), ("libpython", "interpreter"),
          ("kallsyms", "kernel (page faults)"), ("compiled", "compiled engine"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="seconds sampled (default 8)")
    ap.add_argument("--top", type=int, default=30, help="functions listed (default 30)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child(args.seconds + 3.0)
    if shutil.which("perf") is None or not sys.platform.startswith("linux"):
        print("profile_kernels: needs Linux perf (linux-tools)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ENCIRCLE_CACHE_DIR=str(Path(tmp) / "kernels"))
        cmd = [sys.executable, __file__, "--child", "--seconds", str(args.seconds)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env)
        print("compiling the kernels afresh (about a minute) ...", flush=True)
        for line in proc.stdout:
            print(" ", line.strip(), flush=True)
            if line.startswith("ready"):
                break
        data = Path(tmp) / "perf.data"
        subprocess.run(["perf", "record", "-q", "-F", "2000", "-p", str(proc.pid), "-o", str(data),
                        "--", "sleep", str(args.seconds)], check=True)
        for line in proc.stdout:
            print(" ", line.strip())
        proc.wait()
        rep = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--stdio",
                              "--sort", "dso,sym", "-g", "none"],
                             capture_output=True, text=True, check=True).stdout
    rows = []
    for line in rep.splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[0].endswith("%") and not line.startswith("#"):
            dso = " ".join(parts[1:-2])
            rows.append((float(parts[0][:-1]), "compiled" if dso.startswith("[JIT]") else dso,
                         parts[-1]))
    groups = collections.Counter()
    for pct, dso, _ in rows:
        groups[next((label for key, label in _WHERE if key in dso), "other")] += pct
    print("\nwhere the samples run")
    for label, pct in groups.most_common():
        print(f"  {pct:6.2f} %  {label}")
    print(f"\nthe {args.top} busiest functions")
    for pct, dso, sym in rows[:args.top]:
        print(f"  {pct:6.2f} %  {sym}  [{dso}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
