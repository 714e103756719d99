"""What users add, each from this file alone (docs/extending.md): a physics engine, a policy kind
and a motion format, registered here and used by the worlds, the env, the trainer, the command
lines and ONNX with no other file edited. (A reward term of another form: tests/test_env.py.)"""

import numpy as np
import pytest
import torch
from torch import nn

from farm_warp import skeleton as sk
from farm_warp.articulation import HumanoidWorlds, SimConfig
from farm_warp.articulation.config import ENGINES, register_engine
from farm_warp.articulation.mujoco_c import MuJoCoCEngine
from farm_warp.articulation.step_graph import Segment
from farm_warp.motion.formats import FORMATS, register_motion_format, unregister_motion_format
from farm_warp.policy.config import POLICY_KINDS, register_policy_kind
from farm_warp.policy.kinds import Actor


class CountingEngine(MuJoCoCEngine):
    """MuJoCo's C engine, counting the rollouts it runs and the restarts it is asked for."""

    def __init__(self, ctx):
        super().__init__(ctx)
        self.rollouts = 0
        self.restarts = 0

    def segments(self):
        return [Segment(self._count, host=True) if s.host else s for s in super().segments()]

    def _count(self):
        self.rollouts += 1
        self.stepper.run()

    def restart(self, mask):
        self.restarts += 1
        super().restart(mask)


@pytest.fixture
def counting_engine():
    register_engine("counting_c", CountingEngine, "MuJoCo's C engine, counted (a test)", devices=("cpu",))
    yield "counting_c"
    del ENGINES["counting_c"]


def _actions(step: int, n: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(700 + step)
    return (torch.rand(n, sk.NUM_DOFS, generator=g) * 2 - 1) * 0.3


@pytest.mark.parametrize("use_graph", [True, False])
def test_a_registered_engine_steps_the_worlds_as_the_one_it_wraps(counting_engine, use_graph):
    n, steps = 3, 4
    counted = HumanoidWorlds(n, "cpu", SimConfig(physics=counting_engine, cpu_threads=1, use_graph=use_graph))
    plain = HumanoidWorlds(n, "cpu", SimConfig(physics="mujoco_c", cpu_threads=1, use_graph=use_graph))
    assert isinstance(counted.engine, CountingEngine) and counted.physics == counting_engine
    before = counted.engine.rollouts
    for step in range(steps):
        counted.step(_actions(step, n))
        plain.step(_actions(step, n))
    assert counted.engine.rollouts - before == steps  # one rollout of every substep per control step
    assert torch.equal(counted.joint_q, plain.joint_q) and torch.equal(counted.body_pos, plain.body_pos)
    restarts = counted.engine.restarts
    counted.stand_all()
    assert counted.engine.restarts == restarts + 1


def test_a_registered_engine_runs_the_tracking_env_and_is_named_by_the_cli(counting_engine, embedded_library):
    from farm_warp.env import EnvConfig, TrackingEnv
    from farm_warp.utils.cli import Parser, add_physics_flag

    cfg = EnvConfig(num_envs=2, seed=1)
    cfg.sim.physics, cfg.sim.cpu_threads = counting_engine, 1
    env = TrackingEnv(cfg, embedded_library, "cpu")
    rollouts = env.art.engine.rollouts
    for step in range(3):
        env.step(_actions(step, 2))
    assert env.art.engine.rollouts - rollouts == 3
    parser = Parser()
    add_physics_flag(parser, "auto")
    assert parser.parse_args(["--physics", counting_engine]).physics == counting_engine
    assert "counting_c (MuJoCo's C engine, counted (a test))" in " ".join(parser.format_help().split())


def test_an_engine_that_cannot_run_on_the_device_is_refused_by_name(counting_engine):
    from farm_warp.articulation.config import resolve_physics

    with pytest.raises(ValueError, match="'counting_c' .* does not run on cuda"):
        resolve_physics(counting_engine, on_cuda=True)
    with pytest.raises(ValueError, match="must be an identifier"):
        register_engine("auto", CountingEngine, "no")


# ---------------------------------------------------------------------- a policy kind
class FlatMLP(Actor):
    """Every observation flattened into one MLP: a policy kind written in one class."""

    def __init__(self, cfg, obs_shapes, action_dim):
        super().__init__()
        inputs = sum(int(np.prod(shape)) for shape in obs_shapes.values())
        self.net = nn.Sequential(nn.Linear(inputs, 64), nn.ELU(), nn.Linear(64, action_dim))

    def forward(self, obs):
        pre = self.net(torch.cat([obs[k].flatten(1) for k in ("self", "targets", "terrain")], dim=1))
        return torch.tanh(pre), {"pre_tanh": pre}


@pytest.fixture
def flat_mlp():
    register_policy_kind("flat_mlp", FlatMLP)
    yield "flat_mlp"
    del POLICY_KINDS["flat_mlp"]


def test_a_registered_policy_kind_trains_saves_loads_and_exports(flat_mlp, embedded_library, tmp_path):
    from farm_warp.policy.files import load_checkpoint, policy_from_checkpoint
    from farm_warp.policy.onnx_export import export_onnx
    from farm_warp.training.presets import make_config
    from farm_warp.training.runner import Trainer

    cfg = make_config("base", "small", num_envs=4, iterations=2)
    cfg.policy.kind, cfg.evaluation.every = flat_mlp, 0
    trainer = Trainer(cfg, embedded_library, "cpu", tmp_path / "run", progress=False)
    before = [p.clone() for p in trainer.policy.actor.parameters()]
    values = trainer.train()
    assert isinstance(trainer.policy.actor, FlatMLP) and np.isfinite(values["loss/actor_loss"])
    assert any(not torch.equal(a, b) for a, b in zip(before, trainer.policy.actor.parameters(), strict=True))
    ckpt = load_checkpoint(tmp_path / "run")
    policy = policy_from_checkpoint(ckpt, "cpu")
    assert isinstance(policy.actor, FlatMLP)
    obs = {k: torch.randn(3, *v) for k, v in policy.obs_shapes.items()}
    expected, *_ = policy.act(obs, deterministic=True)
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime (in the test extras) runs the exported model")
    path = export_onnx(policy, tmp_path / "flat.onnx", {})
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    out = session.run(None, {k: v.numpy() for k, v in obs.items()})
    np.testing.assert_allclose(out[0], expected.numpy(), atol=1e-5, rtol=0)


# ---------------------------------------------------------------------- a motion format
def read_hinge_csv(path):
    """A made-up format: one row per 30 Hz frame, root position (3), root quaternion x y z w (4),
    then the 69 hinge angles."""
    from farm_warp.motion.clip import MotionFileError, make_clip

    rows = np.loadtxt(path, delimiter=",", ndmin=2)
    if rows.shape[1] != 7 + sk.NUM_DOFS:
        raise MotionFileError(path, f"expected {7 + sk.NUM_DOFS} columns, got {rows.shape[1]}")
    return make_clip(path.stem, str(path), rows[:, :3], rows[:, 3:7], rows[:, 7:])


@pytest.fixture
def hinge_csv():
    register_motion_format("hinge_csv", (".csv",), read_hinge_csv, "hinge-angle .csv")
    yield "hinge_csv"
    unregister_motion_format("hinge_csv")
    assert "hinge_csv" not in FORMATS


def test_a_registered_motion_format_loads_and_is_named_by_the_help(hinge_csv, tmp_path, capsys):
    from farm_warp.motion.formats import motion_sources
    from farm_warp.motion.sources import load_motions

    folder = tmp_path / "mine"
    folder.mkdir()
    t = np.arange(40) / 30.0
    for name, amplitude in (("sway", 0.3), ("nod", 0.1)):
        q = np.zeros((40, sk.NUM_DOFS))
        q[:, 0] = amplitude * np.sin(2 * np.pi * t)
        root = np.column_stack([0.1 * t, np.zeros(40), np.full(40, 0.95)])
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (40, 1))
        np.savetxt(folder / f"{name}.csv", np.column_stack([root, quat, q]), delimiter=",")
    (folder / "notes.csv").write_text("1,2,3\n")  # the reader's own error: skipped, named
    (folder / "header.csv").write_text("x,y,z\n")  # np.loadtxt's ValueError: skipped and named too
    library = load_motions([str(folder)], progress=False)
    assert sorted(library.names) == ["nod", "sway"] and library.datasets == ["mine"]
    err = capsys.readouterr().err
    assert "notes.csv: expected 76 columns, got 3" in err
    assert "header.csv: cannot be read (ValueError: " in err
    assert "hinge-angle .csv" in motion_sources()


# ---------------------------------------------------------------------- plugins: registrations the commands see
def test_plugins_named_in_the_environment_reach_every_command(tmp_path, monkeypatch, capsys):
    from farm_warp import evaluate as evaluate_cli
    from farm_warp import train as train_cli
    from farm_warp.registry import load_plugins

    (tmp_path / "my_farm_plugin.py").write_text(
        "from farm_warp.articulation.config import register_engine\n"
        "from farm_warp.policy.config import register_policy_kind\n"
        "register_engine('plugin_c', 'farm_warp.articulation.mujoco_c:MuJoCoCEngine', 'the C engine, from a plugin',"
        " devices=('cpu',))\n"
        "register_policy_kind('plugin_tracker', 'farm_warp.policy.tracker:FCTracker')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("FARM_WARP_PLUGINS", "my_farm_plugin")
    try:
        assert "my_farm_plugin" in load_plugins()
        assert "plugin_c" in ENGINES and "plugin_tracker" in POLICY_KINDS
        help_text = " ".join(train_cli.build_parser().format_help().split())
        assert "plugin_c (the C engine, from a plugin)" in help_text
        assert "plugin_c" in " ".join(evaluate_cli.build_parser().format_help().split())
    finally:
        ENGINES.pop("plugin_c", None)
        POLICY_KINDS.pop("plugin_tracker", None)
    monkeypatch.setenv("FARM_WARP_PLUGINS", "no_such_farm_plugin")
    assert train_cli.main(["--help"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "FARM_WARP_PLUGINS: cannot import 'no_such_farm_plugin'" in err
