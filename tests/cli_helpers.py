"""Helpers for tests that run the ``troupe`` command in-process."""

from troupe.cli.main import main


def run_cli(argv, capsys):
    """Run ``troupe argv`` -> (exit status, stdout, stderr)."""
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(err):
    """A user error is exactly one line ``troupe: error: ...`` and never a traceback."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("troupe: error: "), err
    assert "Traceback" not in err
