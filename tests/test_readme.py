"""The README's examples run as written, so they cannot rot."""

import os
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _block_after(heading: str) -> str:
    text = README.read_text()
    part = text[text.index(heading):]
    return re.search(r"```python\n(.*?)```", part, re.S).group(1)


def test_python_generation_example_runs(tiny_checkpoint, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(os.environ, "TROUPE_CHECKPOINT", str(tiny_checkpoint))
    exec(compile(_block_after("### From Python"), "README.md", "exec"), {})
    assert "(5, 300, 24, 3)" in capsys.readouterr().out
    assert (tmp_path / "dance.npz").is_file() and (tmp_path / "song.wav").is_file()


def test_readme_opens_with_the_two_commands():
    lines = README.read_text().splitlines()
    block = lines[lines.index("```bash") + 1:lines.index("```")]
    assert [line.split()[0:2] for line in block] == [["make", "demo"], ["make", "test"]]


def test_readme_is_a_front_page():
    """At most 300 lines: the detail lives in docs/, linked from it."""
    text = README.read_text()
    assert len(text.splitlines()) <= 300
    for page in ("generation", "outputs", "training", "data", "metrics", "benchmarks", "experiments"):
        assert f"(docs/{page}.md)" in text


def test_every_benchmark_the_readme_names_exists():
    """Each figure the README states names the benchmark that reproduces it; that script must be there."""
    root = README.parent
    named = set(re.findall(r"python (benchmarks/\w+\.py)", README.read_text()))
    assert {"benchmarks/motion.py", "benchmarks/quality.py", "benchmarks/crowd.py"} <= named
    assert all((root / path).is_file() for path in named)
    assert "at most 0.30 m in" not in README.read_text()  # issue 53: measured 0.36-0.37 m
