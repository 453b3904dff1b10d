"""A catalogue of mistakes, each a one-line error before any compute: every command, given a
bad option, value, file or folder, exits with code 2, writes one line on stderr (no
traceback) naming the offending option, key, path or file, and leaves every file as it was.

The cases run in-process (``jaxquad.cli.main``) and fail before anything is compiled, so the
whole catalogue takes seconds. Damaged sweep and tune folders are made by hand (a manifest,
chunks written by ``storage.write_chunk`` with made-up rows, a checkpoint's metadata)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from jaxquad.cli import main

SWEEP = """
name = "tiny"
seed = 3
n_samples = 4
T = 0.05
dt = 1e-3
chunk_size = 2
variants = ["full"]
sample = [{ name = "mass_scale", path = "plant.m", mode = "scale", dist = "uniform", low = 0.8, high = 1.2 }]
"""

TUNE = """
train = "train.toml"
validation = "train.toml"
start = "start.toml"
train_samples = 2
steps = 2
checkpoint_every = 1
validation_samples = 2
report_samples = 2

[tune]
"attitude.c" = {}
"""

ATTACK = """
D = [2.0, 2.0, 3.0, 20.0, 20.0, 30.0]

[steps]
count = 1

[search]
restarts = 2
steps = 2
"""

GAINS_TOML = Path(__file__).parents[1] / "gains" / "robust_tuned.toml"


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` with its size and modification time."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A folder with one valid input of each kind, an earlier run and a file in the way; cwd."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAXQUAD_LOG_DIR", str(tmp_path / "logs"))
    (tmp_path / "sweep.toml").write_text(SWEEP)
    (tmp_path / "train.toml").write_text(SWEEP)
    (tmp_path / "start.toml").write_text(GAINS_TOML.read_text())
    (tmp_path / "tune.toml").write_text(TUNE)
    (tmp_path / "attack.toml").write_text(ATTACK)
    (tmp_path / "gains.toml").write_text(GAINS_TOML.read_text())
    (tmp_path / "bad.toml").write_text("this is = = not toml\n")
    (tmp_path / "unknown_key.toml").write_text(
        GAINS_TOML.read_text().replace("[position]\n", "[position]\nalphaa = 1\n")
    )
    (tmp_path / "afile").write_text("in the way\n")
    (tmp_path / "folder").mkdir()
    (tmp_path / "earlier").mkdir()
    (tmp_path / "earlier" / "metrics.json").write_text("{}\n")
    return tmp_path


def _run_refused(work: Path, argv: list[str], named: str, capsys) -> str:
    """Run ``jaxquad argv``; assert exit code 2, one line on stderr naming ``named``, nothing written."""
    before = _snapshot(work)
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert named in err, err
    assert _snapshot(work) == before, "files were written or changed"
    return err


SIM = ["simulate", "--scenario", "A", "--T", "0.05"]
REPRO = ["reproduce", "--T", "0.05"]
SW = ["sweep", "sweep.toml"]
TU = ["tune", "tune.toml"]
AT = ["attack", "attack.toml", "--T", "0.05"]

# (argv, what stderr must name); every run would otherwise write into out/
COMMON_RUN_CASES = [
    (["--scenario", "C"], "--scenario"),
    (["--preset", "fancy"], "--preset"),
    (["--dtype", "float16"], "--dtype"),
    (["--T", "0"], "--T"),
    (["--T", "-1"], "--T"),
    (["--T", "nan"], "--T"),
    (["--T", "inf"], "--T"),
    (["--T", "abc"], "--T"),
    (["--dt", "0"], "--dt"),
    (["--dt", "-1e-3"], "--dt"),
    (["--dt=-1e-3"], "--dt"),
    (["--dt", "1e-3x"], "--dt"),
    (["--T", "0.0015"], "T = 0.0015"),
    (["--T", "1e9"], "T = 1000000000.0"),
    (["--T", "1e6"], "save_every"),
    (["--set", "plant.m"], "plant.m"),
    (["--set", "=3"], "--set"),
    (["--set", 'plant.m="abc"'], "plant.m"),
    (["--set", "plant.J=[1,[2],3]"], "plant.J"),
    (["--set", "plant.J=[]"], "plant.J"),
    (["--set", "plant.J=[1,2]"], "plant.J"),
    (["--set", "plant.m=true"], "plant.m"),
    (["--set", "plant.mass=2"], "plant.mass"),
    (["--set", "plant.m=-1"], "plant.m"),
    (["--set", "plant.m=nan"], "plant.m"),
    (["--set", "plant.m=inf"], "plant.m"),
    (["--set", "gains.position.alpha=0.2"], "gains.position.alpha"),
    (["--set", "limits.thrust_min=100"], "limits.thrust_min"),
    (["--gains", "folder"], "--gains"),
    (["--gains", "missing.toml"], "missing.toml"),
    (["--gains", "bad.toml"], "bad.toml"),
    (["--gains", "unknown_key.toml"], "alphaa"),
    (["--disturbance", "folder"], "--disturbance"),
    (["--disturbance", "missing.toml"], "missing.toml"),
    (["--disturbance", "bad.toml"], "bad.toml"),
    (["--disturbance", "gains.toml"], "disturbance file"),
    (["--frobnicate"], "--frobnicate"),
]
OUT_CASES = [
    (["--out", "afile"], "afile"),
    (["--out", "afile/below"], "afile"),
    (["--out", "/proc/jaxquad"], "/proc"),
    (["--out", "earlier"], "--overwrite"),
]


def _with_out(argv: list[str]) -> list[str]:
    return argv if any(a.startswith("--out") for a in argv) else [*argv, "--out", "out"]


@pytest.mark.parametrize(
    ("extra", "named"),
    COMMON_RUN_CASES + OUT_CASES + [(["--save-every", "0"], "--save-every"), (["--save-every", "7"], "save_every")],
)
def test_simulate_refuses(work, capsys, extra, named):
    argv = [*SIM, *extra] if "--scenario" not in extra else ["simulate", "--T", "0.05", *extra]
    _run_refused(work, _with_out(argv), named, capsys)


@pytest.mark.parametrize(("extra", "named"), [c for c in COMMON_RUN_CASES if c[0][0] != "--scenario"] + OUT_CASES)
def test_reproduce_refuses(work, capsys, extra, named):
    _run_refused(work, _with_out([*REPRO, *extra]), named, capsys)


def test_simulate_needs_its_options(work, capsys):
    _run_refused(work, ["simulate", "--out", "out"], "--scenario", capsys)
    _run_refused(work, ["simulate", "--scenario", "A"], "--out", capsys)


def _sweep_config(work: Path, text: str) -> str:
    (work / "sweep.toml").write_text(text)
    return "sweep.toml"


SWEEP_CONFIG_CASES = [
    (SWEEP.replace("n_samples = 4", "n_samples = 0"), "n_samples"),
    (SWEEP.replace("seed = 3", "seed = -1"), "seed"),
    (SWEEP.replace("T = 0.05", "T = 1e7"), "T = 10000000.0"),
    (SWEEP.replace("T = 0.05", "T = 0.0505"), "T = 0.0505"),
    (SWEEP.replace("dt = 1e-3", "dt = -1e-3"), "dt"),
    (SWEEP.replace("chunk_size = 2", "chunk_size = 0"), "chunk_size"),
    (SWEEP.replace('variants = ["full"]', 'variants = ["fulll"]'), "variants"),
    (SWEEP.replace('dist = "uniform"', 'dist = "uniformm"'), "dist"),
    (SWEEP.replace("low = 0.8", "low = 1.5"), "low"),
    (SWEEP.replace('path = "plant.m"', 'path = "plant.mass"'), "plant.mass"),
    (SWEEP.replace("low = 0.8", "low = -2.0"), "plant.m"),
    (SWEEP + "\nfrobnicate = 1\n", "frobnicate"),
    (SWEEP.replace('name = "tiny"', 'name = "tiny"\ngains = "missing.toml"'), "missing.toml"),
    (SWEEP.replace('name = "tiny"', 'name = "tiny"\ngains = "bad.toml"'), "bad.toml"),
    (SWEEP.replace('name = "tiny"', 'name = "tiny"\ndisturbance = "missing.toml"'), "missing.toml"),
    ("n_samples = [", "sweep.toml"),
    ("\x00\xff\xfe binary", "sweep.toml"),
    (SWEEP.replace('name = "tiny"', 'name = "tiny"\ngains = "folder"'), "folder"),
]


@pytest.mark.parametrize(("text", "named"), SWEEP_CONFIG_CASES)
def test_sweep_refuses_a_bad_config(work, capsys, text, named):
    _run_refused(work, ["sweep", _sweep_config(work, text), "--out", "out"], named, capsys)


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--n", "0"], "--n"),
        (["--n", "abc"], "--n"),
        (["--chunk-size", "0"], "--chunk-size"),
        (["--n", "100000000", "--chunk-size", "100000000"], "chunk_size = 100000000"),
        (["--smoke", "--dt", "0.003"], "T = 0.05"),
        (["--seed", "-1"], "--seed"),
        (["--T", "1e7"], "T = 10000000.0"),
        (["--T", "0"], "--T"),
        (["--dt", "-1e-3"], "--dt"),
        (["--dtype", "float16"], "--dtype"),
        (["--worst", "-1"], "--worst"),
        (["--gains", "folder"], "--gains"),
        (["--gains", "missing.toml"], "missing.toml"),
        (["--disturbance", "folder"], "--disturbance"),
        (["--resume"], "--resume"),
        (["--resume", "--overwrite"], "--overwrite"),
        (["--out", "afile"], "afile"),
        (["--out", "afile/below"], "afile"),
        (["--out", "/proc/jaxquad"], "/proc"),
        (["--out", "earlier"], "earlier"),
    ],
)
def test_sweep_refuses(work, capsys, extra, named):
    _run_refused(work, _with_out([*SW, *extra]), named, capsys)


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["sweep", "missing.toml", "--out", "out"], "missing.toml"),
        (["sweep", "folder", "--out", "out"], "folder"),
        (["sweep", "bad.toml", "--out", "out"], "bad.toml"),
        (["sweep", "sweep.toml"], "--out"),
        (["sweep", "--out", "out"], "--report"),
        (["sweep", "sweep.toml", "--report", "earlier", "--out", "out"], "--report"),
        (["sweep", "--report", "earlier", "--n", "3"], "--report"),
        (["sweep", "--report", "nowhere"], "nowhere"),
        (["sweep", "--report", "earlier"], "manifest.json"),
    ],
)
def test_sweep_command_line_refuses(work, capsys, argv, named):
    _run_refused(work, argv, named, capsys)


def _sweep_folder(work: Path, chunks: int = 2) -> Path:
    """A sweep folder of sweep.toml with ``chunks`` chunks written by storage (made-up metric rows)."""
    from jaxquad.sweep import load_config, storage
    from jaxquad.sweep.runner import plan

    out = work / "swept"
    sampler, planned = plan(load_config(work / "sweep.toml"), out, resume=False)
    storage.prepare(out, sampler.config, {"scenario": "scenario"}, resume=False, overwrite=False, count=len(planned))
    for chunk in range(chunks):
        indices = planned[chunk]
        columns = {"sample": indices, "variant": np.asarray(["full"] * len(indices)), "pos_rmse": indices * 0.1}
        storage.write_chunk(out, chunk, columns, {"wall_s": 0.0, "samples": len(indices)})
    return out


@pytest.mark.parametrize("damage", ["empty", "truncated", "not json", "a list"])
def test_a_damaged_manifest_is_named(work, capsys, damage):
    out = _sweep_folder(work)
    text = {"empty": "", "truncated": '{"format": "jaxq', "not json": "\x00\x01", "a list": "[1, 2]"}[damage]
    (out / "manifest.json").write_text(text)
    _run_refused(work, ["sweep", "sweep.toml", "--out", str(out), "--resume"], "manifest.json", capsys)
    _run_refused(work, ["sweep", "--report", str(out)], "manifest.json", capsys)


def test_a_scrambled_results_table_under_report_is_named(work, capsys):
    from jaxquad.sweep import storage

    out = _sweep_folder(work)
    storage.combine(out, 2)
    data = bytearray((out / "results.parquet").read_bytes())
    data[len(data) // 3 : len(data) // 3 + 64] = os.urandom(64)
    (out / "results.parquet").write_bytes(bytes(data[: len(data) - 40]))
    _run_refused(work, ["sweep", "--report", str(out), "--no-plots"], "results.parquet", capsys)


@pytest.mark.parametrize("damage", ["copy of chunk 0", "scrambled", "truncated", "empty", "foreign", "extra rows"])
def test_resume_verifies_each_chunk_and_recomputes_a_bad_one(work, capsys, damage):
    """A chunk file is trusted only when it holds this sweep's planned samples and reads in full;
    any other is named on stderr and left to be computed again (done_chunks drops it)."""
    from jaxquad.sweep import storage

    out = _sweep_folder(work)
    chunk1 = out / "chunks" / "chunk_000001.parquet"
    data = chunk1.read_bytes()
    if damage == "copy of chunk 0":
        chunk1.write_bytes((out / "chunks" / "chunk_000000.parquet").read_bytes())
    elif damage == "scrambled":
        chunk1.write_bytes(data[:8] + os.urandom(len(data) - 16) + data[-8:])
    elif damage == "truncated":
        chunk1.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        chunk1.write_bytes(b"")
    else:
        manifest = json.loads((out / "manifest.json").read_text())
        if damage == "foreign":
            manifest["config_hash"] = "0" * 64
            storage.atomic_write(out / "manifest.json", lambda p: p.write_text(json.dumps(manifest)))
            storage.write_chunk(out, 1, {"sample": np.arange(2, 4), "variant": np.asarray(["full"] * 2)}, {})
            manifest["config_hash"] = json.loads((out / "manifest.json").read_text())["config_hash"]
            (out / "manifest.json").write_text(json.dumps(json.loads((out / "manifest.json").read_text())))
            # the chunk now carries another sweep's hash: put the original manifest back
            from jaxquad.sweep import load_config

            manifest["config_hash"] = load_config(work / "sweep.toml").config_hash()
            (out / "manifest.json").write_text(json.dumps(manifest))
        else:
            storage.write_chunk(out, 1, {"sample": np.arange(0, 4), "variant": np.asarray(["full"] * 4)}, {})
    assert storage.done_chunks(out, [np.arange(0, 2), np.arange(2, 4)]) == {0}  # the plan: 2 samples a chunk
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "chunk_000001.parquet" in err and "computed again" in err, err
    assert not chunk1.exists() and (out / "chunks" / "chunk_000000.parquet").exists()
    with pytest.raises(ValueError, match="chunks \\[1\\] are not finished"):
        storage.combine(out, 2)


def test_chunks_carry_the_config_hash_and_their_first_sample(work):
    import pyarrow.parquet as pq

    from jaxquad.sweep import load_config

    out = _sweep_folder(work)
    meta = json.loads(pq.read_schema(out / "chunks" / "chunk_000001.parquet").metadata[b"jaxquad"])
    assert meta["config_hash"] == load_config(work / "sweep.toml").config_hash() and meta["first_sample"] == 2


TUNE_CONFIG_CASES = [
    (
        TUNE.replace('"attitude.c" = {}', '"position.lam" = { min = 5.0, max = 10.0 }').replace(
            'start = "start.toml"\n', ""
        ),
        "position.lam",
    ),
    (TUNE.replace('"attitude.c" = {}', '"position.lamm" = {}'), "position.lamm"),
    (TUNE.replace('"attitude.c" = {}', '"position.alpha" = { min = 0.4, max = 2.0 }'), "position.alpha.min"),
    (TUNE.replace('"attitude.c" = {}', '"attitude.c" = { min = 5.0, max = 2.0 }'), "attitude.c"),
    (TUNE.replace('"attitude.c" = {}', '"attitude.c" = { factor = 0.5 }'), "factor"),
    (TUNE.replace('"attitude.c" = {}', ""), "tune"),
    (TUNE.replace("steps = 2", "steps = 0"), "steps"),
    (TUNE.replace("steps = 2", "steps = 2\nlearning_rate = -1"), "learning_rate"),
    (TUNE.replace("steps = 2", 'steps = 2\nschedule = "fast"'), "schedule"),
    (TUNE.replace("steps = 2", "steps = 2\nfrobnicate = 1"), "frobnicate"),
    (TUNE.replace('start = "start.toml"', 'start = "nowhere.toml"'), "nowhere.toml"),
    (TUNE.replace('start = "start.toml"', 'start = "bad.toml"'), "bad.toml"),
    (TUNE.replace('train = "train.toml"', 'train = "missing.toml"'), "missing.toml"),
    (TUNE.replace('validation = "train.toml"', 'validation = "bad.toml"'), "bad.toml"),
    (TUNE.replace("[tune]", "[weights]\ntrack = -1.0\n\n[tune]"), "track"),
    ("steps = [", "tune.toml"),
]


@pytest.mark.parametrize(("text", "named"), TUNE_CONFIG_CASES)
def test_tune_refuses_a_bad_config(work, capsys, text, named):
    (work / "tune.toml").write_text(text)
    err = _run_refused(work, [*TU, "--out", "out"], named, capsys)
    if named == "position.lam":  # the start (Table 2: 2) outside the range [5, 10]: named, no silent move
        assert "2.0" in err and "5.0" in err and "10.0" in err


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--steps", "0"], "--steps"),
        (["--report-samples", "-2"], "--report-samples"),
        (["--resume", "--overwrite"], "--overwrite"),
        (["--out", "afile"], "afile"),
        (["--out", "afile/below"], "afile"),
        (["--out", "/proc/jaxquad"], "/proc"),
        (["--out", "earlier"], "--overwrite"),
    ],
)
def test_tune_refuses(work, capsys, extra, named):
    _run_refused(work, _with_out([*TU, *extra]), named, capsys)


@pytest.mark.parametrize(("argv", "named"), [(["tune", "missing.toml", "--out", "o"], "missing.toml"),
                                             (["tune", "folder", "--out", "o"], "folder")])  # fmt: skip
def test_tune_needs_a_config_file(work, capsys, argv, named):
    _run_refused(work, argv, named, capsys)


def _checkpoint(work: Path) -> Path:
    """out/checkpoint.npz as a run of tune.toml would have begun it (its metadata: the inputs' digests)."""
    from jaxquad.tune import inputs, load_tune_config

    digests = inputs.digests(load_tune_config(work / "tune.toml"))
    out = work / "out"
    out.mkdir()
    meta = {"step": 1, "scale": 1.0, "history": [], "config_hash": inputs.run_hash(digests), "inputs": digests}
    np.savez(out / "checkpoint.npz", meta=np.asarray(json.dumps(meta)))
    return out


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ("training sweep seed", "train.toml"),
        ("training sweep gains file", "gains.toml"),
        ("start gains", "start.toml"),
        ("tune config", "tune config"),
    ],
)
def test_resume_refuses_a_changed_input_naming_it(work, capsys, change, named):
    """The checkpoint holds the digest of every file the run reads, not only their names."""
    if change == "training sweep gains file":
        (work / "train.toml").write_text(SWEEP.replace('name = "tiny"', 'name = "tiny"\ngains = "gains.toml"'))
    out = _checkpoint(work)
    if change == "training sweep seed":
        (work / "train.toml").write_text(SWEEP.replace("seed = 3", "seed = 4"))
    elif change == "training sweep gains file":
        (work / "gains.toml").write_text((work / "gains.toml").read_text().replace("[position]", "[position]\n"))
    elif change == "start gains":
        (work / "start.toml").write_text("# edited\n" + (work / "start.toml").read_text())
    else:
        (work / "tune.toml").write_text(TUNE.replace("steps = 2", "steps = 3"))
    _run_refused(work, [*TU, "--out", str(out), "--resume"], named, capsys)


@pytest.mark.parametrize("damage", ["truncated", "empty", "no metadata"])
def test_a_damaged_checkpoint_is_named(work, capsys, damage):
    out = _checkpoint(work)
    path = out / "checkpoint.npz"
    data = path.read_bytes()
    if damage == "no metadata":
        np.savez(path, other=np.zeros(2))
    else:
        path.write_bytes(data[: len(data) // 2] if damage == "truncated" else b"")
    _run_refused(work, [*TU, "--out", str(out), "--resume"], "checkpoint.npz", capsys)


def test_a_checkpoint_without_resume_is_refused(work, capsys):
    out = _checkpoint(work)
    _run_refused(work, [*TU, "--out", str(out)], "--resume", capsys)


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--scenario", "C"], "--scenario"),
        (["--preset", "fancy"], "--preset"),
        (["--T", "0"], "--T"),
        (["--dt", "-1e-3"], "--dt"),
        (["--T", "1e9"], "T = 1000000000.0"),
        (["--restarts", "0"], "--restarts"),
        (["--steps", "-1"], "--steps"),
        (["--seed", "-1"], "--seed"),
        (["--save-every", "0"], "--save-every"),
        (["--set", 'plant.m="abc"'], "plant.m"),
        (["--set", "plant.J=[1,[2],3]"], "plant.J"),
        (["--set", "plant.m=-1"], "plant.m"),
        (["--gains", "folder"], "--gains"),
        (["--gains", "bad.toml"], "bad.toml"),
        (["--out", "afile"], "afile"),
        (["--out", "afile/below"], "afile"),
        (["--out", "/proc/jaxquad"], "/proc"),
        (["--out", "earlier"], "--overwrite"),
    ],
)
def test_attack_refuses(work, capsys, extra, named):
    _run_refused(work, _with_out([*AT, *extra]), named, capsys)


@pytest.mark.parametrize(
    ("text", "named"),
    [
        (ATTACK.replace("D = [2.0, 2.0, 3.0, 20.0, 20.0, 30.0]", "D = [2.0, 2.0]"), "D"),
        (ATTACK + "\nfrobnicate = 1\n", "frobnicate"),
        (ATTACK.replace("restarts = 2", "restarts = 0"), "restarts"),
        ("D = [", "attack.toml"),
    ],
)
def test_attack_refuses_a_bad_config(work, capsys, text, named):
    (work / "attack.toml").write_text(text)
    _run_refused(work, [*AT, "--out", "out"], named, capsys)


def test_version_and_help_are_plain(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("jaxquad ")
    for command in ("simulate", "reproduce", "sweep", "tune", "attack"):
        assert main([command, "--help"]) == 0
        text = capsys.readouterr().out
        assert "`" not in text, command
    assert main(["simulate", "--help"]) == 0
    assert "{A,B}" in capsys.readouterr().out


def test_an_unexpected_error_is_one_line_and_a_log_file(work, capsys, monkeypatch):
    import jaxquad.cli.simulate as simulate

    def broken(args):
        raise RuntimeError("something inside broke")

    monkeypatch.setattr(simulate, "run", broken)
    assert main([*SIM, "--out", "out"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "something inside broke" in err and "Traceback" not in err
    logs = list((work / "logs").glob("error-*.log"))
    assert len(logs) == 1 and "Traceback" in logs[0].read_text() and str(logs[0]) in err


def test_every_sample_is_checked_on_the_host_naming_the_first_invalid_one():
    """check_samples draws every sample (numpy) and names the first whose parameters are
    invalid with its sampled values; the config is validated without the corner check, which
    would refuse it first."""
    from jaxquad.sweep.config import SweepConfig
    from jaxquad.sweep.sampling import check_samples, make_sampler

    entry = {"path": "limits.thrust_min", "name": "thrust_min", "dist": "uniform", "low": 1.0, "high": 40.0}
    config = SweepConfig.model_validate({"n_samples": 50, "T": 0.05, "sample": [entry]})
    drawn = make_sampler(config, "float32").columns(make_sampler(config, "float32").draw(np.arange(50)))["thrust_min"]
    first = int(np.flatnonzero(drawn >= 30.0)[0])
    with pytest.raises(ValueError, match=rf"^sample {first} \(scenario A, thrust_min = {drawn[first]:.6g}\): "):
        check_samples(config)
    check_samples(config.model_copy(update={"n_samples": first}))  # the samples before it pass
