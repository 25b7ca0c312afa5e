"""The README tour's Python block, run as written against a real `tandem up`
(only its address changed to the test platform's), and checked for what the
tour says it does."""

import contextlib
import io
import re

import tandem

from conftest import REPO

ADDRESS = "127.0.0.1:50051"


def tour_python() -> str:
    """The one Python block of the README's "A tour" section."""
    readme = (REPO / "README.md").read_text()
    section = readme.split("\n## A tour\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1, f"the tour has one Python block, not {len(blocks)}"
    return blocks[0]


def test_the_readme_tour_python_block_runs_and_reads_back_its_trial(platform):
    code = tour_python()
    assert f'tandem.Client("{ADDRESS}")' in code, "the tour talks to tandem up's default address"
    scope: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code.replace(ADDRESS, platform), "README.md", "exec"), scope)
    steps, ended, df = scope["steps"], scope["ended"], scope["df"]
    assert isinstance(ended, tandem.v1.Trial) and ended.metrics.steps == len(steps) > 0
    assert all(isinstance(s, tandem.v1.Step) for s in steps)
    assert list(df["step"]) == [s.step for s in steps], "the DataFrame holds the watched steps"
    printed = out.getvalue()
    assert f"{len(steps)} steps, score {ended.metrics.score}" in printed
    assert "executed_action" in printed
