"""What a run tells its user while it works: one line per stage with its time, and
a progress bar with an ETA.

The bar is tqdm's on a terminal; elsewhere (a log file, CI) carriage returns would
pile up into one huge line, so the same text (tqdm's format, with its rate and ETA)
is printed as a line of its own every tenth of the run instead.
"""

from __future__ import annotations

import contextlib
import sys
import time

# the bar's text: simulated time, not steps, is what the run's length is known in
_FORMAT = "{l_bar}{bar}| t = {n:.4g}/{total:.4g} [{elapsed}<{remaining}{postfix}]"
_LINE_FORMAT = "  {percentage:3.0f}%  t = {n:.4g}/{total:.4g}  elapsed {elapsed}, ETA {remaining}{postfix}"
LINES = 10  # progress lines of a run away from a terminal


class Feedback:
    """Stage lines and progress bars on ``stream`` (stdout by default); ``enabled=False``
    (the Python API's default) prints nothing."""

    def __init__(self, stream=None, enabled=True):
        self.stream = stream or sys.stdout
        self.enabled = enabled

    def say(self, text):
        if self.enabled:
            print(text, file=self.stream, flush=True)

    @contextlib.contextmanager
    def stage(self, label):
        """``  label... 1.23 s`` (the label at once, its time when it is done)."""
        if not self.enabled:
            yield
            return
        self.stream.write(f"  {label}... ")
        self.stream.flush()
        t0 = time.perf_counter()
        try:
            yield
        except BaseException:
            self.stream.write("failed\n")
            self.stream.flush()
            raise
        self.stream.write(f"{time.perf_counter() - t0:.2f} s\n")
        self.stream.flush()

    def progress(self, t0, t_end, n, steps0=0):
        return Progress(t0, t_end, n, self.stream, self.enabled, steps0=steps0)


class Progress:
    """Progress in simulated time from t0 to t_end, with particle-steps/s and an ETA.

    The ETA divides what is left by the rate of the last tenth (the terminal bar's
    tqdm smooths the same way): a blast's steps shrink as it runs, so the mean rate
    since the start promises too early an end.  ``particle_steps`` (block steps: the
    particles evaluated) replaces steps x n where not every particle takes each step.
    """

    def __init__(self, t0, t_end, n, stream, enabled=True, tty=None, steps0=0):
        self.t0, self.t_end, self.n, self.stream = float(t0), float(t_end), n, stream
        self.enabled = enabled and t_end > t0
        self.tty = stream.isatty() if tty is None else tty
        self.start = time.perf_counter()
        self.steps0 = steps0  # (a restart starts at its snapshot's step count)
        self.next_line = 1
        self.last = (self.start, self.t0)  # (wall, t) at the last line: its rate is the ETA's
        self.bar = None
        if self.enabled and self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=self.t_end, initial=self.t0, file=stream, bar_format=_FORMAT,
                            dynamic_ncols=True, leave=True)

    def _postfix(self, steps, particle_steps=None):
        elapsed = time.perf_counter() - self.start
        done = (steps - self.steps0) * self.n if particle_steps is None else particle_steps
        return f"{done / elapsed:.3g} particle-steps/s" if elapsed > 0 else ""

    def update(self, t, steps, particle_steps=None):
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(self._postfix(steps, particle_steps), refresh=False)
            self.bar.update(min(t, self.t_end) - self.bar.n)
            return
        frac = (t - self.t0) / (self.t_end - self.t0)
        if frac >= self.next_line / LINES - 1e-12 or t >= self.t_end:
            from tqdm import tqdm

            now = time.perf_counter()
            rate = (t - self.last[1]) / (now - self.last[0]) if now > self.last[0] else None
            self.last = (now, t)
            line = tqdm.format_meter(min(t, self.t_end), self.t_end, now - self.start,
                                     initial=self.t0, bar_format=_LINE_FORMAT, rate=rate,
                                     postfix=self._postfix(steps, particle_steps))
            self.stream.write(line.rstrip() + "\n")
            self.stream.flush()
            while self.next_line / LINES <= frac + 1e-12:
                self.next_line += 1

    def close(self):
        if self.bar is not None:
            self.bar.close()
