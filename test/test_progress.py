"""Progress lines: in place on a terminal, sparse in a log."""

import io

from sled_ros.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_in_a_log_a_line_at_most_every_few_seconds_and_always_the_last():
    log = io.StringIO()
    line = Progress(log, every_s=3600)
    for k in range(100):
        line.show(f'{k} / 100')
    line.show('100 / 100', final=True)
    line.end()
    assert log.getvalue() == '0 / 100\n100 / 100\n'


def test_on_a_terminal_the_line_is_redrawn_in_place():
    term = Terminal()
    line = Progress(term)
    line.show('run 10.00 / 27.43 s')
    line.show('run 9')  # shorter: the rest of the old line is blanked
    line.end()
    assert term.getvalue() == '\rrun 10.00 / 27.43 s\rrun 9              \n'
