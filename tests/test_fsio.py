"""jaxflock.fsio: the one atomic writer (temporary name, fsync, rename) and its JSON."""
import json
import math
import os
import threading

import numpy as np
import pytest

from jaxflock import fsio
from jaxflock.encode import dumps


def test_write_json_is_strict_and_matches_the_cli_encoder(tmp_path):
    body = {"loss": float("nan"), "hi": math.inf, "lo": -math.inf, "a": np.arange(3),
            "x": np.float32(1.5)}
    p = fsio.write_json(tmp_path / "r.json", body)
    text = p.read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert back == {"loss": None, "hi": 1e308, "lo": -1e308, "a": [0, 1, 2], "x": 1.5}
    assert back == json.loads(dumps(body))  # the same values --json prints
    assert text.endswith("\n")


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "f.txt"
    fsio.atomic_write_text(p, "old")
    fsio.atomic_write_bytes(p, b"new", fsync=False)
    assert p.read_bytes() == b"new"
    assert os.listdir(tmp_path) == ["f.txt"]


def test_a_failed_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    p = tmp_path / "f.txt"
    fsio.atomic_write_text(p, "old")

    def broken(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        fsio.atomic_write(p, broken)
    assert p.read_text() == "old"
    assert os.listdir(tmp_path) == ["f.txt"]


def test_temporary_names_differ_per_write_in_one_process(tmp_path):
    p = tmp_path / "f.txt"
    names = {fsio.temp_name(p) for _ in range(100)}
    assert len(names) == 100
    assert all(os.path.basename(n).startswith(".tmp-f.txt-") for n in names)


def test_concurrent_writers_of_one_file_never_collide(tmp_path):
    p = tmp_path / "f.txt"
    errors = []

    def writer(k):
        try:
            for _ in range(20):
                fsio.atomic_write_text(p, str(k) * 1000, fsync=False)
        except Exception as exc:  # noqa: BLE001 - collected and asserted below
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    text = p.read_text()
    assert len(text) == 1000 and len(set(text)) == 1  # one writer's whole file
    assert os.listdir(tmp_path) == ["f.txt"]
