"""Files and values from elsewhere: no code runs from a pickle, bad values name their field, files look ordinary.

(Checkpoints, run-folder locks and resume are in test_train.py; the CLI's bad inputs in test_cli_errors.py.)
"""

from __future__ import annotations

import os
import pickle

import joblib
import numpy as np
import pytest

from robotmover.cli import main
from robotmover.config import EnvConfig, override
from robotmover.demos.omomo import UnsafePickleError, load_omomo, read_omomo_pickle
from robotmover.errors import ConfigError
from test_demos_omomo import make_sequence, write_omomo_fixture


class _Evil:
    """Unpickling this runs ``exec``: it creates ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').close()",)


@pytest.mark.parametrize("how", ["pickle", "joblib", "object array", "gzip"])
def test_a_crafted_omomo_pickle_is_refused_and_runs_nothing(tmp_path, capsys, how):
    """Whether the call sits in a plain pickle, a joblib dump, a nested object array or a compressed file."""
    marker = tmp_path / "pwned"
    data = {0: {**make_sequence("sub1_woodchair_000", 4), "extra": _Evil(marker)}}
    path = tmp_path / "evil.p"
    if how == "pickle":
        path.write_bytes(pickle.dumps(data))
    elif how == "object array":
        data[0]["extra"] = np.array([_Evil(marker), 1], dtype=object)
        joblib.dump(data, path)
    else:
        joblib.dump(data, path, compress=("gzip", 3) if how == "gzip" else 0)
    with pytest.raises(UnsafePickleError, match="refused: the pickle names builtins.exec"):
        load_omomo(path)
    assert main(["demos", "import-omomo", str(path), "--out", str(tmp_path / "o.npz")]) == 2
    assert "builtins.exec" in capsys.readouterr().err
    assert not marker.exists(), "the crafted pickle ran code"
    assert not (tmp_path / "o.npz").exists()


@pytest.mark.parametrize("compress", [0, 3, ("gzip", 3), ("bz2", 3), ("xz", 3), ("lzma", 3)])
def test_genuine_omomo_files_load_compressed_or_not(tmp_path, compress):
    """The restricted unpickler reads what joblib.dump writes (numpy arrays, strings, numpy scalars)."""
    seq = {**make_sequence("sub1_woodchair_000", 8), "gender": np.str_("male"), "betas": np.float32(0.5)}
    path = tmp_path / "x.p"
    joblib.dump({0: seq}, path, compress=compress)
    data = read_omomo_pickle(path)
    np.testing.assert_array_equal(data[0]["trans"], seq["trans"])
    assert data[0]["gender"] == "male"
    write_omomo_fixture(path, [make_sequence("sub1_woodchair_000")])
    demos, _ = load_omomo(path)
    assert len(demos) == 1


def test_npz_files_get_the_checkpoints_mode_and_foreign_files_our_error(tmp_path):
    """0644 under umask 022 (not mkstemp's 0600); a non-zip file is ours to explain, not numpy's."""
    old = os.umask(0o022)
    try:
        out = tmp_path / "c.npz"
        assert main(["demos", "generate", "--object", "chair", "--count", "1", "--out", str(out)]) == 0
    finally:
        os.umask(old)
    assert oct(out.stat().st_mode & 0o777) == oct(0o644)
    from robotmover.demos.storage import DemoFileError, load_demos

    junk = tmp_path / "junk.npz"
    junk.write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(DemoFileError, match="not a zip archive") as e:
        load_demos(junk)
    assert "allow_pickle" not in str(e.value)


def test_a_1000_km_mesh_does_not_build(tmp_path):
    import trimesh

    from robotmover.scenes.mesh import load_mesh_object
    from robotmover.scenes.objects import GraspPoint

    path = tmp_path / "cube.obj"
    trimesh.creation.box((1.0, 1.0, 1.0)).export(path)
    grasp = GraspPoint(name="edge", pos=(-0.2, 0.0, 0.5), quat=(0.0, 0.0, 0.0, 1.0), thickness=0.02)
    with pytest.raises(ValueError, match=r"would be 1e\+06 x 1e\+06 x 1e\+06 m \(scale 1000000.0\).*0.05-10 m"):
        load_mesh_object(path, name="big", category="chair", grasp=grasp, density=100.0, scale=1.0e6)
    with pytest.raises(ValueError, match=r"would be 0.001 x 0.001 x 0.001 m.*scale=0.001 for millimetres"):
        load_mesh_object(path, name="tiny", category="chair", grasp=grasp, density=100.0, scale=1.0e-3)


@pytest.mark.parametrize("assignment, words", [
    ("solver.substeps=0", "SolverConfig.substeps must be >= 1, got 0"),
    ("solver.cone=round", "unknown cone 'round' (SolverConfig.cone)"),
    ("solver.njmax=0", "SolverConfig.njmax must be >= 1"),
    ("num_envs=0", "EnvConfig.num_envs must be >= 1, got 0"),
    ("seed=-1", "EnvConfig.seed must be in [0, 2147483647]"),
    ("control_dt=0", "EnvConfig.control_dt must be > 0.0"),
    ("reward.w_pos=nan", "RewardConfig.w_pos must be a finite number, got nan"),
    ("reward.torque=1e-3", "RewardConfig.torque must be <= 0.0"),
    ("reward.chain_weights=1,1,1", "RewardConfig.chain_weights needs 5 values"),
    ("reward.chain_weights=1,1,1,1,-1", "RewardConfig.chain_weights must be >= 0.0"),
    ("reset.mass_scale=1.3,0.7", "ResetConfig.mass_scale must be a range (low, high) with 0.0 < low <= high"),
    ("reset.ik_iterations=1.5", "expected an integer, got '1.5'"),
    ("termination.object_tilt_max=inf", "TerminationConfig.object_tilt_max must be a finite number"),
    ("action.clip=0", "ActionConfig.clip must be > 0.0"),
    ("cuda_graph=maybe", "expected true or false, got 'maybe'"),
    ("demo_category=sofa", "unknown demo_category 'sofa' (EnvConfig.demo_category)"),
])
def test_every_config_value_is_checked_where_it_is_defined(assignment, words):
    with pytest.raises(ConfigError) as e:
        override(EnvConfig(), [assignment])
    assert words in str(e.value) and assignment in str(e.value)


def test_train_config_values_are_checked_and_json_configs_too():
    import dataclasses

    from robotmover.train.config import TrainConfig, config_from_dict

    for assignment, words in (("iterations=0", "TrainConfig.iterations must be >= 1"),
                              ("nan_reset_share_max=1.5", "TrainConfig.nan_reset_share_max must be in [0.0, 1.0]"),
                              ("ppo.gamma=1.1", "PPOConfig.gamma must be in [0.0, 1.0]"),
                              ("ppo.activation=relu6", "unknown activation 'relu6'"),
                              ("ppo.hidden_dims=32,0", "PPOConfig.hidden_dims must be >= 1")):
        with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace("(", r"\(")):
            override(TrainConfig(), [assignment])
    data = dataclasses.asdict(TrainConfig())
    data["env"]["solver"]["substeps"] = "10"
    with pytest.raises(ConfigError, match="config.json: SolverConfig.substeps must be an integer, got '10'"):
        config_from_dict(data, where="config.json")
    data = dataclasses.asdict(TrainConfig())
    data["ppo"]["lr"] = 1.0
    with pytest.raises(ConfigError, match="PPOConfig has no field.*'lr'"):
        config_from_dict(data)


def test_a_stored_config_from_before_the_welded_legs_keeps_its_jointed_legs():
    """Re-evaluating a run trained with jointed SD legs must not switch it to the welded default."""
    import dataclasses

    from robotmover.train.config import TrainConfig, config_from_dict

    data = dataclasses.asdict(TrainConfig())
    assert config_from_dict(data).env.weld_legs is None  # a current config keeps the default
    del data["env"]["weld_legs"]
    assert config_from_dict(data).env.weld_legs is False
    data["env"]["weld_legs"] = True
    assert config_from_dict(data).env.weld_legs is True
    data["env"]["mode"] = "fd"
    with pytest.raises(ConfigError, match="weld_legs=true needs mode sd"):
        config_from_dict(data)


def test_demonstrations_of_another_category_are_refused_unless_asked_for(tmp_path):
    from robotmover.env import MoveEnv

    path = tmp_path / "table.npz"
    assert main(["demos", "generate", "--object", "table", "--count", "2", "--out", str(path)]) == 0
    with pytest.raises(ValueError, match="holds table demonstrations, but 'chair' trains on chair ones"):
        MoveEnv._load_bank(EnvConfig(object="chair", demos=str(path)))
    bank = MoveEnv._load_bank(EnvConfig(object="chair", demos=str(path), demo_category="table"))
    assert bank.category == "table"
