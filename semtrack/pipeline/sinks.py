"""Sinks that write no files."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .base import RunContext, Step

if TYPE_CHECKING:
    from tqdm import tqdm


class ProgressSink:
    """A tqdm progress bar over the run's frames (to stderr; gone when the run ends)."""

    def __init__(self, desc: str = "replay", enabled: bool = True) -> None:
        self.desc = desc
        self.enabled = enabled
        self._bar: tqdm | None = None

    def open(self, context: RunContext) -> None:
        from tqdm import tqdm

        self._bar = tqdm(
            total=context.total, desc=self.desc, unit="frame", leave=False, mininterval=0.5, disable=not self.enabled
        )

    def write(self, step: Step) -> None:
        if self._bar is not None:
            self._bar.update(1)

    def close(self) -> dict[str, object]:
        self.abort()
        return {}

    def abort(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
