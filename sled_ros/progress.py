"""One progress line on stderr: redrawn in place on a terminal; in a log (not a terminal),
a line at most every few seconds, so that a CI log or a redirected run stays readable."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, stream: TextIO | None = None, every_s: float = 5.0):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every_s = every_s
        self._last_text, self._last_shown = '', float('-inf')

    def show(self, text: str, final: bool = False) -> None:
        """Show `text`; `final`: always shown (the last state before `end`)."""
        now = time.monotonic()
        if text == self._last_text or not (self.tty or final or now - self._last_shown >= self.every_s):
            return
        if self.tty:
            self.stream.write(f'\r{text:<{len(self._last_text)}}')
        else:
            self.stream.write(text + '\n')
        self.stream.flush()
        self._last_text, self._last_shown = text, now

    def end(self) -> None:
        if self.tty and self._last_text:
            self.stream.write('\n')
            self.stream.flush()
        self._last_text = ''
