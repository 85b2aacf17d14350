"""SIGINT/SIGTERM as a flag for the recorder and player loops, never an exception mid-call."""
from __future__ import annotations

import signal


class StopFlag:
    """Install before rclpy.init(): rclpy's handlers (which shut the context down) chain to it.

    A KeyboardInterrupt raised inside an rclpy call surfaces as an unrelated error while the
    context is still up; a flag the loop checks leaves nothing half done, e.g. a bag half closed.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.previous = {sig: signal.signal(sig, self._on_signal)
                         for sig in (signal.SIGINT, signal.SIGTERM)}

    @property
    def raised(self) -> bool:
        return self.signum is not None

    def _on_signal(self, signum: int, _frame) -> None:
        self.signum = signum

    def restore(self) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
