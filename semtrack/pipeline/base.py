"""The pipeline's vocabulary: what a run tells its sinks (``RunContext``, ``Step``) and what a sink
is (``Sink``). It imports only the data layer, so that the file sinks of ``semtrack.io`` can
implement it without depending on the localizer or the tracker."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from ..types import Estimate, Frame, Observation

if TYPE_CHECKING:
    from ..floorplan.model import Floorplan
    from ..geometry import Grid


@dataclass(frozen=True)
class RunContext:
    """What every sink may need to know about a run before its first frame.

    :param plan: the floorplan tracked in.
    :param name: the source's name (input path, ``walk 3``), used in messages.
    :param total: number of frames when known (progress bars), else None.
    :param metadata: provenance (``semtrack.provenance``): written by file sinks as they are.
    :param grid: the tracker's grid (set by ``run``).
    """

    plan: Floorplan
    name: str = "run"
    total: int | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    grid: Grid | None = None


@dataclass(frozen=True)
class Step:
    """One frame's passage through the pipeline, as sinks receive it."""

    index: int
    frame: Frame
    observation: Observation | None
    estimate: Estimate


@runtime_checkable
class Sink(Protocol):
    """Receives a run's steps: ``open`` once, ``write`` per frame, then ``close`` or ``abort``."""

    def open(self, context: RunContext) -> None: ...

    def write(self, step: Step) -> None: ...

    def close(self) -> dict[str, object]: ...

    def abort(self) -> None: ...
