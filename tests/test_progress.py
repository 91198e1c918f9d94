"""The progress line: redrawn in place on a terminal, plain lines in a log."""

import io

from deltafield.progress import Progress


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_log_lines_every_tenth_with_rate_and_time_left():
    clock, out = FakeClock(), io.StringIO()
    with Progress(100, "frames", label="sequence", stream=out, clock=clock, log_interval_s=1e9) as bar:
        for _ in range(100):
            clock.t += 0.5
            bar.advance()
    lines = out.getvalue().splitlines()
    # the first frame, then one per tenth (the last is the 100th)
    assert len(lines) == 11
    assert lines[0] == "sequence: 1/100 frames, 2.00 frames/s, 0:50 left"
    assert lines[5].startswith("sequence: 50/100 frames, 2.00 frames/s, 0:25 left")
    assert lines[-1].startswith("sequence: 100/100 frames")
    assert "\r" not in out.getvalue()


def test_log_line_after_the_interval_even_within_a_tenth():
    clock, out = FakeClock(), io.StringIO()
    bar = Progress(1000, stream=out, clock=clock, log_interval_s=30.0)
    for _ in range(20):
        clock.t += 10.0
        bar.advance()
    # first frame, then every third frame (30 s apart); no tenth reached
    assert len(out.getvalue().splitlines()) == 1 + 19 // 3


def test_terminal_redraws_one_line_and_ends_it():
    clock, out = FakeClock(), Terminal()
    with Progress(4, "frames", stream=out, clock=clock) as bar:
        for _ in range(4):
            clock.t += 1.0
            bar.advance()
    text = out.getvalue()
    assert text.count("\r") == 4 and text.endswith("\n") and text.count("\n") == 1
    assert "[########################] 4/4 frames, 1.00 frames/s, 0:00 left" in text


def test_disabled_writes_nothing():
    out = io.StringIO()
    with Progress(3, stream=out, enabled=False) as bar:
        bar.advance(3)
    assert out.getvalue() == "" and bar.done == 3
