"""A plain sink for srm_stand.daq.acquisition.Acquisition: keeps what would be published."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ['ListSink', 'wait_for']


class ListSink:
    """Records every event the acquisition hands to its sink."""

    def __init__(self) -> None:
        self.records: list[Any] = []
        self.blocks: list[Any] = []
        self.gaps: list[Any] = []
        self.notices: list[Any] = []
        #: ('block', sensor_id) per block and ('end_batch',) per end of a received frame, in order
        self.calls: list[tuple[str, ...]] = []

    def record_start(self, rs: Any) -> None:
        self.records.append(rs)

    def block(self, block: Any) -> None:
        self.blocks.append(block)
        self.calls.append(('block', block.sensor_id))

    def end_batch(self) -> None:
        self.calls.append(('end_batch',))

    def gap(self, gap: Any) -> None:
        self.gaps.append(gap)

    def notice(self, notice: Any) -> None:
        self.notices.append(notice)

    def texts(self, level: str | None = None) -> list[str]:
        return [n.text for n in self.notices if level is None or n.level == level]

    def samples(self, sensor: str) -> np.ndarray:
        """Every received sample of ``sensor``, in order (gaps not filled)."""
        parts = [b.samples for b in self.blocks if b.sensor_id == sensor]
        return np.concatenate(parts) if parts else np.empty(0)


def wait_for(cond: Any, timeout: float = 30.0, what: str = 'condition') -> None:
    """Poll ``cond()`` until true; AssertionError naming ``what`` after ``timeout`` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')
