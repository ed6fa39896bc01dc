"""The demo without training: the fixed joint-space controller reaches its targets, the random one does not; CLI output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from armrepro.demo.demo import main, run_demo
from armrepro.demo.joint_controller import JointSpaceController
from armrepro.logs import read_reach_log
from armrepro.task import ArmReachEnv


def test_controller_drives_each_joint_towards_its_target() -> None:
    c = JointSpaceController(ArmReachEnv())
    u = c.excitation(np.array([0.5, 0.5]), np.zeros(2), np.array([1.0, 0.5]))  # shoulder must flex
    assert u[0] > u[1]  # anterior > posterior deltoid
    assert u[2] == pytest.approx(u[3])  # the elbow is on target: brachialis = triceps short head
    u = c.excitation(np.array([0.5, 1.0]), np.array([0.0, -2.0]), np.array([0.5, 1.0]))  # elbow extending fast
    assert u[2] > u[3]  # damping: the elbow flexor brakes
    assert np.all((0 <= c.excitation(np.zeros(2), np.zeros(2), np.array([9.0, -9.0]))) &
                  (c.excitation(np.zeros(2), np.zeros(2), np.array([9.0, -9.0])) <= 1))


@pytest.mark.parametrize("strength", [1.0, 0.5])
def test_joint_controller_reaches_the_targets_and_the_random_one_mostly_not(tmp_path: Path, strength: float) -> None:
    joint = run_demo(8, 0, strength, "joint", out=tmp_path / "j", gif=False)
    assert joint.reaches["success"].all()
    log = read_reach_log(joint.mcap)
    assert log.steps["reach"].nunique() == 8 and joint.gif is None
    rnd = run_demo(8, 0, strength, "random", out=tmp_path / "r", gif=False)
    assert rnd.reaches["success"].mean() < joint.reaches["success"].mean()


def test_cli_prints_what_it_shows_and_where_it_wrote(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    main(["--reaches", "2", "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert "fixed joint-space reach controller" in text and "success 1.00 (2/2)" in text
    assert f"wrote {tmp_path / 'demo.mcap'}" in text and f"wrote {tmp_path / 'demo.gif'}" in text
    assert (tmp_path / "demo.gif").stat().st_size > 0


def test_cli_rejects_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["--controller", "pid"])
    assert "invalid choice" in capsys.readouterr().err
    (tmp_path / "f").write_text("")
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "f")])
    assert "is a file" in capsys.readouterr().err
