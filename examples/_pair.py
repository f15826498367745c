"""Rewrite ``quickstart.ipynb`` from ``quickstart.py`` (its ``# %%`` cells): ``python
examples/_pair.py``. ``tests/test_examples.py`` checks that the two hold the same cells."""
import json
import os
import re

HERE = os.path.dirname(os.path.abspath(__file__))


def cells(script_text: str) -> list[tuple[str, str]]:
    """(kind, source) of each ``# %%`` cell; markdown cells lose their leading ``# ``."""
    out = []
    for chunk in re.split(r"^# %%", script_text, flags=re.M)[1:]:
        head, _, body = chunk.partition("\n")
        if head.strip() == "[markdown]":
            lines = [re.sub(r"^# ?", "", ln) for ln in body.strip("\n").splitlines()]
            out.append(("markdown", "\n".join(lines)))
        else:
            out.append(("code", body.strip("\n")))
    return out


def notebook(script_text: str) -> dict:
    nb_cells = []
    for kind, src in cells(script_text):
        lines = src.splitlines(keepends=True)
        cell = {"cell_type": kind, "metadata": {}, "source": lines}
        if kind == "code":
            cell.update(execution_count=None, outputs=[])
        nb_cells.append(cell)
    return {"cells": nb_cells, "metadata": {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"}}, "nbformat": 4, "nbformat_minor": 5}


if __name__ == "__main__":
    with open(os.path.join(HERE, "quickstart.py")) as f:
        nb = notebook(f.read())
    with open(os.path.join(HERE, "quickstart.ipynb"), "w") as f:
        json.dump(nb, f, indent=1)
        f.write("\n")
    print("wrote", os.path.join(HERE, "quickstart.ipynb"))
