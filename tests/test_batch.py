"""`skingim batch`: a corpus on a Dask LocalCluster and on the local process pool, one malformed
input among them, reruns that skip up-to-date outputs, and the rules for outputs batch did not write."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from skingim.animation import Animation
from skingim.batch import RECORD_SUFFIX, plan_batch
from skingim.cli import main
from skingim.codec.settings import EncodeSettings
from skingim.io import load_animation, save_animation

# small and fast: 8 frames, 4 bones, the smallest width, no DT video (skinning + corrections)
FAST = ["--width", "32", "--bones", "4", "--dt", "off", "--no-progress"]
THRESHOLD = 0.3  # the default correction threshold, percent of the smallest frame's diagonal


@pytest.fixture(scope="module")
def corpus(datasets, tmp_path_factory):
    """Three 8-frame clips of two shared datasets as npz, and a fourth with a NaN vertex."""
    folder = tmp_path_factory.mktemp("corpus")
    syd = load_animation(datasets / "sydney_md2" / "sydney.md2")
    bone = load_animation(datasets / "dembones_bone" / "anim.npz")
    clips = {"sydney_a": (syd, 0), "sydney_b": (syd, 100), "bone_a": (bone, 0)}
    paths = {}
    for name, (anim, start) in clips.items():
        paths[name] = folder / f"{name}.npz"
        save_animation(Animation(P=anim.P[start:start + 8], F=anim.F, fps=30.0), paths[name])
    P = bone.P[200:208].astype(np.float32)
    P[3, 5, 1] = np.nan
    paths["broken"] = folder / "broken.npz"
    np.savez(paths["broken"], vertices=P, faces=bone.F.astype(np.int32), fps=30.0)
    return paths


def _last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def _check_encoded(row, path):
    """A row's figures against the file it names and the source clip."""
    size = path.stat().st_size
    assert row["status"] == "encoded" and row["error"] == ""
    assert row["frames"] == 8 and row["bytes_total"] == size
    np.testing.assert_allclose(row["bpvf_total"], 8 * size / (8 * row["vertices"]))
    assert row["error_measure"] == "vertex"
    assert 0 < row["mean_error_pct"] <= row["max_error_pct"] <= THRESHOLD * 1.01
    assert row["seconds"] > 0


def test_dask_cluster_four_inputs_one_malformed_then_rerun(corpus, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "out"
    inputs = [str(corpus[k]) for k in ("sydney_a", "broken", "sydney_b", "bone_a")]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        args = ["batch", *inputs, "-o", str(out), "--scheduler", cluster.scheduler_address, *FAST, "--json"]
        assert main(args) == 2  # an input failed: exit 2 after the summary
        captured = capsys.readouterr()
        res = json.loads(captured.out.strip().splitlines()[-1])
        assert "1 of 4 inputs failed" in captured.err and "broken.npz" in captured.err
        assert res["runner"] == "dask"
        assert (res["inputs"], res["encoded"], res["skipped"], res["failed"]) == (4, 3, 0, 1)
        assert sorted(p.name for p in out.glob("*.sgim")) == ["bone_a.sgim", "sydney_a.sgim", "sydney_b.sgim"]
        rows = {r["input"]: r for r in res["results"]}
        bad = rows[inputs[1]]
        assert bad["status"] == "failed" and "broken.npz" in bad["error"] and "NaN" in bad["error"]
        for inp in (inputs[0], inputs[2], inputs[3]):
            _check_encoded(rows[inp], out / (rows[inp]["output"].rsplit("/", 1)[-1]))
        # the CSV and the JSON lines hold the same rows, in the order of the inputs
        with open(out / "batch_summary.csv", newline="") as fh:
            table = list(csv.DictReader(fh))
        assert [r["input"] for r in table] == inputs
        assert table[1]["status"] == "failed" and table[1]["error"] == bad["error"]
        lines = [json.loads(x) for x in (out / "batch_summary.jsonl").read_text().splitlines()]
        assert lines == res["results"]
        assert float(table[0]["bpvf_total"]) == pytest.approx(lines[0]["bpvf_total"])
        # the decoded file is the clip it came from
        from skingim.codec.decoder import Decoder

        with Decoder(out / "bone_a.sgim") as d:
            assert d.n_frames == 8
        # second run: nothing encoded, the outputs and their records untouched
        stamps = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.suffix in (".sgim", ".json")}
        assert len(stamps) == 6
        assert main(args) == 2
        again = _last_json(capsys)
        assert (again["encoded"], again["skipped"], again["failed"]) == (0, 3, 1)
        assert {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.name in stamps} == stamps
        # skipped rows repeat the recorded figures
        for r0, r1 in zip(res["results"], again["results"], strict=True):
            if r0["status"] == "encoded":
                assert r1["status"] == "skipped" and r1["bytes_total"] == r0["bytes_total"]
                assert r1["max_error_pct"] == r0["max_error_pct"]


def test_process_pool_two_inputs_then_changed_settings(corpus, tmp_path, capsys):
    out = tmp_path / "pool"
    inputs = [str(corpus["sydney_a"]), str(corpus["bone_a"])]
    assert main(["batch", *inputs, "-o", str(out), "--workers", "2", *FAST, "--json"]) == 0
    res = _last_json(capsys)
    assert res["runner"] == "processes" and (res["encoded"], res["failed"]) == (2, 0)
    for r in res["results"]:
        _check_encoded(r, out / r["output"].rsplit("/", 1)[-1])
    first = {r["input"]: r["bytes_total"] for r in res["results"]}
    # other settings: the stale outputs were written by batch, so they are encoded again and replaced
    changed = [a if a != "4" else "2" for a in FAST]  # 2 bones
    assert main(["batch", *inputs, "-o", str(out), "--workers", "1", *changed, "--json"]) == 0
    res2 = _last_json(capsys)
    assert (res2["encoded"], res2["skipped"]) == (2, 0)
    for r in res2["results"]:
        _check_encoded(r, out / r["output"].rsplit("/", 1)[-1])
        rec = json.loads((out / (r["output"].rsplit("/", 1)[-1] + RECORD_SUFFIX)).read_text())
        assert rec["summary"]["bones"] == 2 and rec["summary"]["bytes_total"] == r["bytes_total"]
    assert {r["input"]: r["bytes_total"] for r in res2["results"]} != first


def test_outputs_batch_did_not_write_are_refused(corpus, tmp_path):
    settings = EncodeSettings(width=32, bones=4, dt="off")
    out = tmp_path / "o"
    out.mkdir()
    foreign = out / "sydney_a.sgim"
    foreign.write_bytes(b"someone else's file")
    jobs = plan_batch([corpus["sydney_a"], corpus["bone_a"]], out, settings)
    assert [j.action for j in jobs] == ["refuse", "encode"]
    assert "not written by this batch" in jobs[0].reason and "--force" in jobs[0].reason
    assert [j.action for j in plan_batch([corpus["sydney_a"]], out, settings, force=True)] == ["encode"]
    missing = plan_batch([tmp_path / "nowhere.npz"], out, settings)[0]
    assert missing.action == "refuse" and "nowhere.npz: no such file" in missing.reason
    assert foreign.read_bytes() == b"someone else's file"  # planning never touches a file
    # an output edited after batch wrote it is foreign too: its record no longer describes it
    (out / ("sydney_a.sgim" + RECORD_SUFFIX)).write_text(json.dumps(
        {"tool": "skingim batch", "key": jobs[0].key, "output_sha256": "0" * 64}))
    assert plan_batch([corpus["sydney_a"]], out, settings)[0].action == "refuse"
    # two inputs with one output name, and a summary file of someone else's: refused before any work
    from skingim.errors import SkingimError

    other = tmp_path / "elsewhere"
    other.mkdir()
    twin = other / "sydney_a.npz"
    twin.write_bytes(corpus["sydney_a"].read_bytes())
    with pytest.raises(SkingimError, match="same output name"):
        plan_batch([corpus["sydney_a"], twin], out, settings)
    (out / "batch_summary.csv").write_text("my,own,table\n")
    assert main(["batch", str(corpus["bone_a"]), "-o", str(out), *FAST]) == 2
    assert (out / "batch_summary.csv").read_text() == "my,own,table\n"
    assert not (out / "bone_a.sgim").exists()


def test_key_follows_content_and_settings(corpus, tmp_path):
    """The skip key changes with the input's bytes and with any setting, not with its mtime."""
    import os

    settings = EncodeSettings(width=32, bones=4, dt="off")
    src = tmp_path / "clip.npz"
    src.write_bytes(corpus["sydney_a"].read_bytes())
    key = plan_batch([src], tmp_path / "o", settings)[0].key
    os.utime(src, (1, 1))
    assert plan_batch([src], tmp_path / "o", settings)[0].key == key
    assert plan_batch([src], tmp_path / "o", EncodeSettings(width=32, bones=5, dt="off"))[0].key != key
    src.write_bytes(corpus["sydney_b"].read_bytes())
    assert plan_batch([src], tmp_path / "o", settings)[0].key != key


def _victim(corpus, tmp_path):
    """A copy of a good clip under another name: the kill hook picks its worker by the name."""
    victim = tmp_path / "victim.npz"
    victim.write_bytes(corpus["bone_a"].read_bytes())
    return str(victim)


def test_pool_worker_killed_loses_only_its_input(corpus, tmp_path, capsys, monkeypatch):
    """A worker process SIGKILLs itself (a real kill of a real process, as the OOM killer would) on
    one input, on its first try and on its retry: that input alone fails, naming the signal; the
    inputs queued behind it and those on the other worker are encoded."""
    from skingim.batch import KILL_HOOK

    victim = _victim(corpus, tmp_path)
    monkeypatch.setenv(KILL_HOOK, "victim.npz")
    out = tmp_path / "killed"
    inputs = [str(corpus["sydney_a"]), victim, str(corpus["sydney_b"]), str(corpus["bone_a"])]
    assert main(["batch", *inputs, "-o", str(out), "--workers", "2", *FAST, "--json"]) == 2
    res = _last_json(capsys)
    assert (res["encoded"], res["failed"]) == (3, 1)
    rows = {r["input"]: r for r in res["results"]}
    assert rows[victim]["status"] == "failed"
    assert rows[victim]["error"].startswith("worker killed by signal 9") and "retry" in rows[victim]["error"]
    for inp in (inputs[0], inputs[2], inputs[3]):
        _check_encoded(rows[inp], out / (rows[inp]["output"].rsplit("/", 1)[-1]))
    assert not (out / "victim.sgim").exists()


def test_pool_worker_killed_once_retry_succeeds(corpus, tmp_path, capsys, monkeypatch):
    """The worker dies on the input's first try only: the retry in a fresh worker encodes it."""
    from skingim.batch import KILL_HOOK, KILL_ONCE

    victim = _victim(corpus, tmp_path)
    marks = tmp_path / "marks"
    marks.mkdir()
    monkeypatch.setenv(KILL_HOOK, "victim.npz")
    monkeypatch.setenv(KILL_ONCE, str(marks))
    out = tmp_path / "once"
    inputs = [victim, str(corpus["sydney_a"])]
    assert main(["batch", *inputs, "-o", str(out), "--workers", "1", *FAST, "--json"]) == 0
    res = _last_json(capsys)
    assert (res["encoded"], res["failed"]) == (2, 0)
    assert (marks / "victim.npz.killed").exists()  # the first worker did die
    for r in res["results"]:
        _check_encoded(r, out / r["output"].rsplit("/", 1)[-1])


def test_dask_worker_killed_loses_only_its_input(corpus, tmp_path, capsys, monkeypatch):
    """On a Dask cluster of worker processes (nannies restart them), the killed task is rerun by the
    scheduler (allowed-failures 1 here: two tries), then reported as KilledWorker for that input."""
    distributed = pytest.importorskip("distributed")
    import dask
    from skingim.batch import KILL_HOOK

    victim = _victim(corpus, tmp_path)
    monkeypatch.setenv(KILL_HOOK, "victim.npz")
    out = tmp_path / "dask_killed"
    inputs = [str(corpus["sydney_a"]), victim, str(corpus["bone_a"])]
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=None) as cluster:
        args = ["batch", *inputs, "-o", str(out), "--scheduler", cluster.scheduler_address, *FAST, "--json"]
        assert main(args) == 2
    res = _last_json(capsys)
    assert (res["encoded"], res["failed"]) == (2, 1)
    rows = {r["input"]: r for r in res["results"]}
    assert rows[victim]["status"] == "failed" and "KilledWorker" in rows[victim]["error"]
    assert rows[victim]["error"].startswith("worker killed while encoding it")
    for inp in (inputs[0], inputs[2]):
        _check_encoded(rows[inp], out / (rows[inp]["output"].rsplit("/", 1)[-1]))
