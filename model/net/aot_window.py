"""Window graphs compiled ahead of time (AOTInductor), kept in an on-disk cache.

Why not torch.compile alone: its front end (dynamo) evaluates guards and marshals the inputs
on every call, about a third of what one stream's causal window costs here
(benchmarks/bench_window_graph.py, docs/bench/window_graph.json: 1 thread, the committed
student, per window call 0.76 ms through torch.compile, 0.55 ms as a package, outputs equal
within 1e-6). An AOTInductor package is the same inductor code behind a C++ entry point with
no guards: the window function is exported once per input shape (torch.export, 1-2 s),
compiled into a package (15-25 s on 2 cores) and loaded (~10 ms).

Packages are named by a digest of everything they depend on (torch version, CPU capability,
the exported graph's code, its constants' bytes, the input shapes), so a later start, or a
ProcessPool worker compiling the same shape, loads instead of compiling. Two processes that
compile the same package race harmlessly: each writes a private temporary file and renames it
into place (atomic on one file system).

A package is a shared library, so loading one runs its code. The cache is used only when its
directory belongs to this user and nobody else can write to it; otherwise packages go to a
fresh private temporary directory and nothing is reused.

Cache directory: $UMSD_CACHE_DIR/aoti, default ~/.cache/umsd/aoti; the MAX_PACKAGES most recently
used packages are kept.
"""
from __future__ import annotations

import hashlib
import os
import stat
import tempfile
import warnings
from pathlib import Path

import torch

FORMAT = "umsd-aoti-1"  # bump when the way packages are built changes
# packages kept (~5 MB each): the benchmark alone makes ~14 shapes, and every new checkpoint
# or torch version makes new ones; the least recently used go first
MAX_PACKAGES = 64


_PRIVATE: dict[Path, Path] = {}  # refused directory -> this process's temporary stand-in


def cache_dir() -> Path:
    """The package directory: created 0700 if missing; a private temporary one (one per
    process) when the configured directory is not safe to load code from (owned by another
    user, or writable by group or others)."""
    root = Path(os.environ.get("UMSD_CACHE_DIR") or Path.home() / ".cache" / "umsd") / "aoti"
    try:
        root.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = root.stat()
        if st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return root
    except OSError:
        pass
    if root not in _PRIVATE:
        _PRIVATE[root] = Path(tempfile.mkdtemp(prefix="umsd-aoti-"))
    return _PRIVATE[root]


def prune(d: Path, keep: int = MAX_PACKAGES) -> None:
    """Delete all but the `keep` most recently used packages in d (loading one touches it)."""
    pkgs = sorted(d.glob("window-*.pt2"), key=lambda p: p.stat().st_mtime, reverse=True)
    for p in pkgs[keep:]:
        try:
            p.unlink()
        except OSError:  # another process pruned it first
            pass


def digest(ep: torch.export.ExportedProgram, args: tuple) -> str:
    """sha1 over what the compiled package depends on (module doc)."""
    h = hashlib.sha1()
    for part in (FORMAT, torch.__version__, torch.backends.cpu.get_cpu_capability(), ep.graph_module.code,
                 repr([(tuple(a.shape), str(a.dtype)) for a in args])):
        h.update(part.encode())
        h.update(b"\0")
    for name, v in sorted({**ep.constants, **ep.state_dict}.items()):
        h.update(name.encode())
        if isinstance(v, torch.Tensor):
            h.update(f"{tuple(v.shape)}{v.dtype}".encode())
            h.update(v.detach().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
        else:
            h.update(repr(v).encode())
    return h.hexdigest()


class _Window(torch.nn.Module):
    """torch.export takes a Module; the window function's weights are its closure's constants."""

    def __init__(self, fn):
        super().__init__()
        self.fn = fn

    def forward(self, *args):
        return self.fn(*args)


class Package:
    """A loaded package, called like the window function. Its C++ kernels index the inputs as
    laid out at export time and check nothing, so this wrapper does, per call (~10 us): the
    shapes and dtypes must be the export's (a wrong one would read out of bounds), and the
    strides are made the export's (all contiguous). Without the latter, states coming back out
    of a previous call (some are views) were read wrongly: a 0.085 error on the second window
    of the compile test."""

    def __init__(self, runner, args: tuple):
        self.runner = runner
        self.specs = [(a.shape, a.dtype) for a in args]

    def __call__(self, *args):
        if len(args) != len(self.specs):
            raise ValueError(f"window package takes {len(self.specs)} tensors, got {len(args)}")
        for i, (a, (shape, dtype)) in enumerate(zip(args, self.specs)):
            if a.shape != shape or a.dtype != dtype:
                raise ValueError(f"window package argument {i}: {tuple(a.shape)} {a.dtype}, compiled for "
                                 f"{tuple(shape)} {dtype}")
        return self.runner(*[a if a.is_contiguous() else a.contiguous() for a in args])


def compile_window(fn, args: tuple) -> Package:
    """fn (plain tensors in, a tuple of tensors out) as a loaded AOTInductor package for exactly
    these input shapes (contiguous) -> a callable with fn's signature returning a list of
    tensors. Raises whatever export or the compiler raises (the caller falls back)."""
    args = tuple(a.contiguous() for a in args)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # torch-internal deprecations, nothing to act on
        ep = torch.export.export(_Window(fn), args, strict=False)
        d = cache_dir()
        path = d / f"window-{digest(ep, args)}.pt2"
        if not path.is_file():
            fd, tmp = tempfile.mkstemp(dir=d, prefix=".compiling-", suffix=".pt2")
            os.close(fd)
            try:
                torch._inductor.aoti_compile_and_package(ep, package_path=tmp)
                os.replace(tmp, path)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            prune(d)
        else:
            path.touch()  # recently used: prune keeps it
        return Package(torch._inductor.aoti_load_package(str(path)), args)
