"""The MuJoCo passive viewer, closed so that the interpreter can exit after it."""

from __future__ import annotations

import threading


class PassiveViewer:
    """`mujoco.viewer.launch_passive`'s handle, plus the render thread it starts.

    That thread is a daemon the handle does not expose, and it tears GLFW down after `close()` returns; an
    interpreter that exits first segfaults or hangs (measured under Xvfb: 2 of 6 runs), so `close()` joins it.
    """

    def __init__(self, model, data, key_callback=None):
        import mujoco.viewer

        before = set(threading.enumerate())
        self.handle = mujoco.viewer.launch_passive(model, data, key_callback=key_callback)
        self._threads = [thread for thread in threading.enumerate() if thread not in before]

    def is_running(self) -> bool:
        return self.handle.is_running()

    def lock(self):
        return self.handle.lock()

    def sync(self) -> None:
        self.handle.sync()

    def set_text(self, left: str, right: str) -> None:
        """Text in the window's top-left corner: a column of labels and one of values."""
        self.handle.set_texts((None, None, left, right))

    @property
    def user_scn(self):
        return self.handle.user_scn

    def close(self, timeout: float = 10.0) -> None:
        self.handle.close()
        for thread in self._threads:
            thread.join(timeout=timeout)
