"""The stylizer interface: what the live server (runtime/server.py), `umsd live` (runtime/live.py)
and the benchmark drive, declared once.

Three implementations, one interface (as aiortc's tracks: one small abstract shape, trivial
concrete ones for tests and demos):
  - `Stylizer` (runtime/stream.py): the UMSD streaming model in this process;
  - `ProcessPool` (runtime/procpool.py): the same model in N worker processes, behind handles;
  - `PassThroughStylizer` (runtime/passthrough.py): output = input, for tests, demos and a
    machine without a checkpoint.
Each stream's state is the implementation's own type (StreamState, RemoteState, PassThroughState),
made by `init_state` and taken and returned by every call; the caller holds it, the stylizer
keeps nothing per stream (the pool keeps its streams' states in the workers until
`close_state`).
"""
from __future__ import annotations

from typing import Any, Protocol, TypeVar, runtime_checkable

from umsd_live.model.motion.frames import PoseFrames

S = TypeVar("S")


@runtime_checkable
class StylizerProtocol(Protocol[S]):
    name: str  # what the server's hello message reports
    runs_inline: bool  # True: cheap enough to step on the event loop (no worker thread)
    default_style: str | None
    checkpoint_path: str | None  # the model's file (a pool's workers load it), None for the pass-through
    settings: Any  # StreamSettings of the model (runtime/stream.py), None for the pass-through
    # add_style registers example clips (runtime/admission.py StyleClips reads them); False: the
    # pass-through, which takes a .bvh style as its own name and reads nothing
    loads_clips: bool
    style_length: int | None  # frames of the style bank's examples (the graphs' shape); None: no bank

    @property
    def styles(self) -> list[str]: ...

    def init_state(self, style: str | None = None, seed: int = 0, strength: float = 1.0) -> S:
        """A new stream: style (default: default_style), noise seed, style strength."""
        ...

    def close_state(self, st: S) -> None:
        """The stream ended: release what the stylizer holds for it."""
        ...

    def step(self, frames: PoseFrames, st: S) -> tuple[PoseFrames, S]: ...

    def step_many(self, items: list[tuple[PoseFrames, S]]) -> list:
        """Several streams at once: per stream (frames, state), or the exception that rejected its input."""
        ...

    def flush(self, st: S) -> tuple[PoseFrames, S]:
        """End of stream: the frames still held back."""
        ...

    def add_style(self, name: str, positions: Any) -> None:
        """Register an example clip's raw root-relative positions (S, 63) as the style `name`."""
        ...

    def remove_style(self, name: str) -> None: ...

    def set_style(self, st: S, style: str, crossfade_s: float | None = None) -> S: ...

    def set_strength(self, st: S, x: float) -> S: ...

    def blend(self, st: S, a: str, b: str, w: float) -> S: ...

    def set_ground(self, st: S, on: bool) -> S: ...

    def warmup(self, n_streams: int = 1, fps: float = 60.0) -> float | None:
        """Make the steady state's graphs now; the seconds it took, None when there is nothing to warm."""
        ...

    def graphs(self) -> dict:
        """How the windows run (compiled / traced); {} when that is not this stylizer's to say."""
        ...

    def close(self) -> None:
        """Stop what the stylizer runs (a pool's worker processes)."""
        ...
