"""A stylizer with the real one's interface (runtime/stylizer.py) whose output is its input.

`umsd live` falls back to it when the streaming model (runtime/stream.py) or a default
checkpoint is not there, and tests and benchmarks use it to measure the plumbing alone.
It keeps the same explicit-state discipline: every setting lives in `PassThroughState`,
which the methods take and return; nothing is hidden on the stylizer object.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, replace

from umsd_live.model.motion.frames import PoseFrames


@dataclass(frozen=True)
class PassThroughState:
    style: str
    strength: float = 1.0
    blend: tuple[str, str, float] | None = None  # (a, b, w): w = weight of b
    crossfade_s: float = 0.0
    frames: int = 0  # frames seen (so tests can check the state really flows through step)


class PassThroughStylizer:
    """Implements StylizerProtocol (runtime/stylizer.py)."""

    name = "passthrough"
    delay_s = 0.0  # added latency: none
    runs_inline = True  # cheap enough to call on the event loop (no worker thread)
    checkpoint_path = None  # no model: nothing for a process pool to share out
    settings = None  # no window engine, nothing to compile
    loads_clips = False  # a .bvh style is its own name (_resolve): there is nothing to read or register
    style_length = None  # no style bank

    def __init__(self, styles: tuple[str, ...] = ("neutral",), style: str | None = None) -> None:
        self.styles = list(styles)
        self.default_style = self._resolve(style) if style else self.styles[0]

    @classmethod
    def from_checkpoint(cls, path: str | None = None, style: str | None = None) -> "PassThroughStylizer":
        return cls(style=style)

    def _resolve(self, name_or_path: str) -> str:
        if name_or_path in self.styles:
            return name_or_path
        if name_or_path.lower().endswith(".bvh"):
            if not os.path.isfile(name_or_path):
                raise FileNotFoundError(f"style clip {name_or_path}: no such file")
            return name_or_path
        raise KeyError(f"unknown style {name_or_path!r}; styles: {', '.join(self.styles)} or a .bvh clip")

    def init_state(self, style: str | None = None, seed: int = 0, strength: float = 1.0) -> PassThroughState:
        """seed is accepted for the interface's sake (no noise here)."""
        return PassThroughState(self._resolve(style) if style else self.default_style, strength=float(strength))

    def close_state(self, state: PassThroughState) -> None:
        """Nothing held per stream."""

    def step(self, frames: PoseFrames, state: PassThroughState) -> tuple[PoseFrames, PassThroughState]:
        return frames, replace(state, frames=state.frames + len(frames))

    def step_many(self, batch: list[tuple[PoseFrames, PassThroughState]]) -> list[tuple[PoseFrames, PassThroughState]]:
        return [self.step(f, s) for f, s in batch]

    def flush(self, state: PassThroughState) -> tuple[PoseFrames, PassThroughState]:
        """Nothing is held back: no frames."""
        return PoseFrames.empty(), state

    def warmup(self, n_streams: int = 1, fps: float = 60.0) -> None:
        """Nothing to warm up."""
        return None

    def graphs(self) -> dict:
        return {}

    def close(self) -> None:
        """Nothing runs."""

    def add_style(self, name: str, positions) -> None:
        """(StyleClips does not call it: loads_clips is False) one more style name; positions unused."""
        if name not in self.styles:
            self.styles.append(name)

    def remove_style(self, name: str) -> None:
        if name in self.styles:
            self.styles.remove(name)

    def set_style(self, state: PassThroughState, name_or_path: str, crossfade_s: float | None = None) -> PassThroughState:
        cf = 0.5 if crossfade_s is None else float(crossfade_s)
        return replace(state, style=self._resolve(name_or_path), blend=None, crossfade_s=cf)

    def set_strength(self, state: PassThroughState, x: float) -> PassThroughState:
        return replace(state, strength=float(x))

    def blend(self, state: PassThroughState, a: str, b: str, w: float) -> PassThroughState:
        return replace(state, blend=(self._resolve(a), self._resolve(b), float(w)))

    def set_ground(self, state: PassThroughState, on: bool) -> PassThroughState:
        """Accepted and ignored: the input is published unchanged, so it is grounded already."""
        return state
