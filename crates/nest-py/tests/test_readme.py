"""The ten-line example of python/README.md runs and prints the numbers of
`cargo xtask eval` for the same checkpoint, to the last digit."""

import contextlib
import io
import json
import os
import re

from conftest import ROOT


def test_the_python_readme_example_prints_xtask_eval_s_numbers(xtask, tmp_path):
    text = (ROOT / "python/README.md").read_text()
    block = re.search(r"<!-- nest_rs example -->\n```python\n(.*?)```", text, re.S).group(1)
    assert len(block.strip().splitlines()) <= 11
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(block, "python/README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    printed = out.getvalue()
    js = tmp_path / "eval.json"
    table = xtask("eval", "--checkpoint", "weights/eth_ucy-zara1.safetensors", "--json", js)
    row = json.loads(js.read_text())["rows"]["rows"][0]
    nest_row = next(l for l in printed.splitlines() if l.startswith("| nest |"))
    assert nest_row in table
    last = printed.strip().splitlines()[-1].split()
    assert [float(last[-2]), float(last[-1])] == [row["minADE_20"], row["minFDE_20"]]
    assert last[-2] == repr(row["minADE_20"])
