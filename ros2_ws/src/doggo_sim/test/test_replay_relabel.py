"""A stage that changes the fall penalty re-rewards the carried buffer's falls, and only them."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import yaml
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer

from doggo_sim.learning.replay_relabel import charge_falls, charge_falls_in_file
from doggo_sim.learning.train import init_from


def _buffer() -> ReplayBuffer:
    """Six transitions: a fall at 2, a time-limit end at 4, the rest mid-episode."""
    obs, act = spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (2,), np.float32)
    buf = ReplayBuffer(16, obs, act, device="cpu", handle_timeout_termination=True)
    for i in range(6):
        done = i in (2, 4)
        info = {"TimeLimit.truncated": i == 4}
        o = np.full((1, 3), i, np.float32)
        buf.add(o, o, np.zeros((1, 2)), np.array([-1.0]), np.array([done]), [info])
    return buf


def test_only_falls_are_charged_not_time_limit_ends():
    buf = _buffer()
    assert charge_falls(buf, 100.0) == 1
    assert buf.rewards[:6, 0].tolist() == [-1.0, -1.0, -101.0, -1.0, -1.0, -1.0]
    assert charge_falls(buf, -100.0) == 1  # a lower penalty gives it back
    assert buf.rewards[:6, 0].tolist() == [-1.0] * 6


def test_init_from_re_rewards_the_copied_buffer_by_the_change_in_penalty(tmp_path, capsys):
    src = tmp_path / "src"
    (src / "checkpoints").mkdir(parents=True)
    with (src / "checkpoints" / "latest_buffer.pkl").open("wb") as f:
        pickle.dump(_buffer(), f)
    (src / "checkpoints" / "latest_model.zip").write_bytes(b"model")
    (src / "checkpoints" / "latest.json").write_text('{"steps": 6}')
    (src / "config.yaml").write_text(yaml.safe_dump({"env": {"fall_penalty": 30.0}}))
    init_from(src, tmp_path / "dst", fall_penalty=100.0)
    with (tmp_path / "dst" / "checkpoints" / "latest_buffer.pkl").open("rb") as f:
        got = pickle.load(f)
    assert got.rewards[2, 0] == pytest.approx(-71.0)  # -1 - (100 - 30)
    assert "1 falls in the buffer re-rewarded by -70" in capsys.readouterr().out
    with (src / "checkpoints" / "latest_buffer.pkl").open("rb") as f:
        assert pickle.load(f).rewards[2, 0] == -1.0  # the source run is left as it was
    init_from(src, tmp_path / "same", fall_penalty=30.0)  # no change: the buffer is a copy
    same = (tmp_path / "same" / "checkpoints" / "latest_buffer.pkl").read_bytes()
    assert same == (src / "checkpoints" / "latest_buffer.pkl").read_bytes()


def test_charge_falls_in_file_round_trips(tmp_path):
    path = tmp_path / "b.pkl"
    with path.open("wb") as f:
        pickle.dump(_buffer(), f)
    assert charge_falls_in_file(path, 5.0) == 1
    with path.open("rb") as f:
        assert pickle.load(f).rewards[2, 0] == pytest.approx(-6.0)
