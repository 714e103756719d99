"""Each preset's values, pinned to the presets table of docs/reference.md (so the two cannot drift), and
what each preset must be: complete at construction, the stage's rules applied."""

import dataclasses
import math
from pathlib import Path

import pytest

from farm_warp.training.presets import PRESETS, make_config

TABLE_DOC = Path(__file__).resolve().parents[1] / "docs" / "reference.md"  # the presets table
COLUMNS = (
    "preset",
    "stage",
    "envs",
    "transformer",
    "action head",
    "critic",
    "log-std",
    "PD targets",
    "PPO",
    "lr actor / critic",
    "speeds",
    "ground, termination",
    "start bins",
    "eval every",
)


def sci(x: float) -> str:
    exponent = math.floor(math.log10(x))
    mantissa = round(x / 10**exponent, 6)
    return f"{mantissa:g}e{exponent}"


def preset_row(name: str, stage: str) -> list[str]:
    """A preset's row of the presets table, from its config."""
    c = make_config(stage, name)
    p, e, o = c.policy, c.env, c.ppo
    pd = (
        f"residual, {e.sim.action_scale:g} rad"
        if e.residual_actions
        else f"absolute, {e.sim.action_scale / math.pi:g} x pi rad"
    )
    speeds = f"{e.speed_min:g}" if e.speed_min == e.speed_max else f"{e.speed_min:g}-{e.speed_max:g}"
    bins = f"{e.start_bins.seconds:g} s, floor {e.start_bins.uniform_floor:g}" if e.start_bins.enabled else "off"
    return [
        name,
        stage,
        str(e.num_envs),
        f"{p.token_dim}-d x {p.layers} ({p.heads} heads, ff {p.feedforward})",
        " x ".join(map(str, p.output_hidden)),
        " x ".join(map(str, p.critic_hidden)),
        f"{p.log_std:g}",
        pd,
        f"{o.epochs} x {e.num_envs * o.horizon // o.minibatches}"
        + (", compiled" if o.compile else "")
        + (" + rollout" if o.compile_rollout else ""),
        f"{sci(o.actor_lr)} / {sci(o.critic_lr)}",
        speeds,
        f"{e.terrain.kind}, {e.termination_distance:g} m",
        bins,
        str(c.evaluation.every),
    ]


def readme_rows() -> list[list[str]]:
    lines = TABLE_DOC.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| preset | stage |"))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    assert tuple(header) == COLUMNS, header
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip().strip("`") for c in line.strip().strip("|").split("|")])
    return rows


def test_the_readme_table_states_every_preset_as_the_code_builds_it():
    rows = readme_rows()
    assert [(r[0], r[1]) for r in rows] == [(n, s) for n in PRESETS for s in ("base", "farm")]
    for row in rows:
        assert row == preset_row(row[0], row[1]), f"docs/reference.md presets table, {row[0]} / {row[1]}"


@pytest.mark.parametrize("name", list(PRESETS))
def test_a_preset_is_complete_when_built(name):
    base, farm = make_config("base", name), make_config("farm", name)
    assert base.preset == farm.preset == name
    assert (base.env.speed_min, base.env.speed_max) == (1.0, 1.0) and (farm.env.speed_min, farm.env.speed_max) == (
        1.0,
        1.5,
    )
    # the FARM stage keeps its base's policy sizes; its policy is the residual MoE on the base tracker
    assert base.policy == dataclasses.replace(farm.policy, kind="tracker") == PRESETS[name]("base").policy
    assert (base.policy.kind, farm.policy.kind) == ("tracker", "residual_moe")
    assert make_config("farm", name, variant="fa_only").policy.kind == "tracker"  # fine-tunes the base itself
    assert farm.ppo.actor_lr < base.ppo.actor_lr
