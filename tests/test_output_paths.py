"""Output paths with any character reach Hydra quoted (issue 37, item 5), and export/replay never write
through a symlink or over a file they did not write (items 6 and 7)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from armrepro.cli.overrides import path_override, quote_value
from armrepro.config import compose_config
from armrepro.stages.common import grid_overrides, runs_root
from armrepro.study.expand import expand_grid

REPO = Path(__file__).resolve().parents[1]
#: directory names that Hydra's override grammar would parse unquoted
HOSTILE = ["ünï", "a,b", "a=b", "it's", 'q"uote', "sp ace", "x${y}", "${profile.name}", "back\\slash", "end\\",
           "a\\'b", "[list]", "~tilde", "c:d", "日本"]


@pytest.mark.parametrize("name", HOSTILE)
def test_a_quoted_path_reads_back_unchanged(name: str) -> None:
    assert compose_config(["profile=smoke", "out_root=" + quote_value(f"o/{name}")]).out_root == f"o/{name}"


@pytest.mark.parametrize("name", ["ünï", "a,b=c", "it's", "x${y}"])
def test_a_stage_grid_lives_under_the_outputs_it_was_given(name: str, tmp_path: Path) -> None:
    outputs = tmp_path / name
    grid = expand_grid("smoke", grid_overrides(outputs, "smoke", "batched", ["algo=td3", "seed=0"]))
    assert grid and all(r.run_dir.is_relative_to(runs_root(outputs, "smoke") / "batched") for r in grid)
    assert path_override("out_root", outputs).startswith("out_root='")


@pytest.mark.parametrize("name", ["ünï", "a,b", "a=b", "it's"])
def test_a_stage_on_such_outputs_says_its_runs_are_missing(name: str, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """The issue's `--outputs "o/ünï"`: the stage's own message, not a Hydra parse traceback; nothing written."""
    from armrepro.stages.evaluate import main

    monkeypatch.chdir(REPO)  # params.yaml: the stage's defaults
    outputs = tmp_path / "o" / name
    with pytest.raises(SystemExit) as exc:
        main(["--profile", "smoke", "--backend", "batched", "--outputs", str(outputs)])
    msg = str(exc.value.code)
    assert msg.startswith(f"evaluate: no runs of profile 'smoke' (backend batched) under {outputs}/runs/smoke"), msg
    assert "\n" not in msg, msg  # one line (sys.exit: exit status 1)
    assert list(tmp_path.rglob("*")) == []



# --- export and replay: no overwrite without --force, no symlinks, no foreign sidecar ------------------
@pytest.fixture()
def copied_run(smoke_her_runs: dict[str, Path], tmp_path: Path) -> Path:
    """The session's DDPG-HER smoke run, copied into an ``outputs/runs`` tree of this test's own."""
    import shutil

    src = smoke_her_runs["ddpg"]
    dst = tmp_path / "outputs" / src.relative_to(src.parents[6])
    shutil.copytree(src, dst)
    return dst


def _refused(main, argv: list[str], capsys: pytest.CaptureFixture[str],  # type: ignore[no-untyped-def]
             *words: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 1, err
    assert err.count("\n") == 1 and "error: " in err and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.timeout(300)
def test_export_refuses_to_overwrite_and_never_reads_a_foreign_sidecar(copied_run: Path, tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("onnxruntime")
    from armrepro.controllers.export import main, sidecar_path

    out = tmp_path / "deploy" / "x.onnx"
    out.parent.mkdir()
    out.write_bytes(b"someone's file")
    _refused(main, [str(copied_run), "--out", str(out)], capsys, str(out), "--force")
    assert out.read_bytes() == b"someone's file"
    out.unlink()
    sidecar_path(out).write_text('{"my": "data"}')  # a sidecar export did not write: refused, then replaced
    _refused(main, [str(copied_run), "--out", str(out)], capsys, "x.json", "--force")
    assert not out.exists()
    main([str(copied_run), "--out", str(out), "--force"])
    assert "wrote" in capsys.readouterr().out
    assert json.loads(sidecar_path(out).read_text())["onnx_file"] == "x.onnx"
    sidecar_path(out).write_text("not json {")
    main([str(copied_run), "--out", str(out), "--force"])  # nothing of the old sidecar is read
    assert json.loads(sidecar_path(out).read_text())["format"] == "armrepro.actor/1"
    capsys.readouterr()


@pytest.mark.timeout(300)
def test_export_and_replay_never_write_through_a_symlinked_directory(copied_run: Path, tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    from armrepro.controllers.export import main as export_main
    from armrepro.controllers.replay import main as replay_main

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "replay.gif").write_bytes(b"precious")
    (elsewhere / "actor.onnx").write_bytes(b"precious")
    outputs = copied_run.parents[6]
    rel = copied_run.relative_to(outputs / "runs")
    for kind, main, argv in (("replays", replay_main, ["--reaches", "1"]), ("exports", export_main, [])):
        link = outputs / kind / rel
        link.parent.mkdir(parents=True)
        link.symlink_to(elsewhere, target_is_directory=True)
        _refused(main, [str(copied_run), *argv], capsys, str(link), "symlink")
        _refused(main, [str(copied_run), *argv, "--force"], capsys, "symlink")  # --force does not follow it
        link.unlink()
        (outputs / kind / rel.parts[0]).rename(outputs / kind / "real")
        (outputs / kind / rel.parts[0]).symlink_to(outputs / kind / "real", target_is_directory=True)
        _refused(main, [str(copied_run), *argv], capsys, "symlink")  # a link higher up the tree, too
    named = tmp_path / "named"
    named.symlink_to(elsewhere, target_is_directory=True)  # an --out that is a link: refused as well
    _refused(replay_main, [str(copied_run), "--reaches", "1", "--out", str(named)], capsys, "symlink")
    assert _tree(elsewhere) == {"replay.gif": b"precious", "actor.onnx": b"precious"}


@pytest.mark.timeout(300)
def test_replay_refuses_to_overwrite_and_an_out_that_is_a_file(copied_run: Path, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    from armrepro.controllers.replay import main

    out = tmp_path / "r"
    main([str(copied_run), "--reaches", "1", "--no-gif", "--out", str(out)])
    capsys.readouterr()
    before = _tree(out)
    assert list(before) == ["replay.mcap"]
    _refused(main, [str(copied_run), "--reaches", "1", "--no-gif", "--out", str(out)], capsys, "replay.mcap exists",
             "--force")
    assert _tree(out) == before
    main([str(copied_run), "--reaches", "2", "--no-gif", "--out", str(out), "--force"])
    capsys.readouterr()
    assert sorted(_tree(out)) == ["replay.mcap"]  # replaced in place, no .part left
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    _refused(main, [str(copied_run), "--reaches", "1", "--out", str(a_file)], capsys, str(a_file), "not a directory")
    _refused(main, [str(copied_run), "--reaches", "1", "--out", str(a_file / "sub")], capsys, "not a directory")
    assert a_file.read_text() == "x"


@pytest.mark.timeout(300)
def test_a_foreign_sidecar_is_one_line_naming_it(copied_run: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("onnxruntime")
    from armrepro.controllers.export import export_actor, sidecar_path
    from armrepro.controllers.replay import main

    onnx = export_actor(copied_run, tmp_path / "a.onnx", check=4).onnx_path
    for text in ('{"my": "data"}', "not json {", '{"format": "armrepro.actor/1", "input": {"segments": [{}]}}'):
        sidecar_path(onnx).write_text(text)
        with pytest.raises(SystemExit) as exc:
            main([str(copied_run), "--reaches", "1", "--no-gif", "--out", str(tmp_path / "r"), "--onnx", str(onnx)])
        err = capsys.readouterr().err
        assert exc.value.code == 1 and err.count("\n") == 1 and str(sidecar_path(onnx)) in err, err
        assert "not an exported actor's sidecar" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


# --- hostile ONNX files given to replay --onnx ---------------------------------------------------------
def _graph(path: Path, out_dim: int, dtype: str) -> None:
    """An ONNX model from obs float32 [batch, 8] to 'excitation' [batch, out_dim] of ``dtype`` (zeros)."""
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    elem = {"float": TensorProto.FLOAT, "double": TensorProto.DOUBLE}[dtype]
    w = numpy_helper.from_array(np.zeros((8, out_dim), dtype=np.float32), "w")
    nodes = [helper.make_node("MatMul", ["obs", "w"], ["y"])]
    nodes.append(helper.make_node("Cast", ["y"], ["excitation"], to=elem))
    graph = helper.make_graph(nodes, "hostile", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", 8])],
                              [helper.make_tensor_value_info("excitation", elem, ["batch", out_dim])], [w])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(path))


@pytest.mark.timeout(300)
def test_replay_refuses_hostile_onnx_files_with_one_line(copied_run: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("onnxruntime")
    import shutil

    from armrepro.controllers.export import ONNX_MAX_BYTES, export_actor, sidecar_path
    from armrepro.controllers.replay import main

    good = export_actor(copied_run, tmp_path / "good.onnx", check=4)
    cases = {"shape": ("its output is float32 (2, 8)",), "dtype": ("its output is float64",),
             "garbage": ("not a loadable ONNX model",), "huge": ("more than the 256.0 MiB an exported actor",)}
    for name, words in cases.items():
        onnx_path = tmp_path / f"{name}.onnx"
        if name == "shape":
            _graph(onnx_path, 8, "float")
        elif name == "dtype":
            _graph(onnx_path, 6, "double")
        elif name == "garbage":
            onnx_path.write_bytes(bytes(range(256)) * 64)
        else:
            with onnx_path.open("wb") as f:
                f.truncate(ONNX_MAX_BYTES + 1)  # sparse: nothing of it is read
        shutil.copy(good.sidecar_path, sidecar_path(onnx_path))
        out = tmp_path / f"replay-{name}"
        with pytest.raises(SystemExit) as exc:
            main([str(copied_run), "--reaches", "1", "--no-gif", "--out", str(out), "--onnx", str(onnx_path)])
        err = capsys.readouterr().err
        assert exc.value.code == 1 and err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert str(onnx_path) in err and all(w in err for w in words), (name, err)
        assert not out.exists(), name  # refused before the replay directory is made
