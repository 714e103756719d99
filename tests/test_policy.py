"""FC tracker and FARM's residual MoE: equivalence at init, DEA, SAR labels, freezing, strict loading."""

import copy
import dataclasses
import math

import pytest
import torch

from farm_warp.policy import ActorCritic, BaseWeightsError, dea_assignment, speed_labels
from farm_warp.policy.files import load_base_weights
from farm_warp.policy.moe import router_loss, top1_assignment, top2_assignment
from farm_warp.policy.tracker import EncoderLayer
from farm_warp.ppo import PPO, PPOConfig, RolloutStorage
from farm_warp.training.presets import PRESETS

SHAPES = {"self": (358,), "targets": (15, 433), "terrain": (256,)}


def _obs(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {k: torch.randn(n, *v, generator=g) for k, v in SHAPES.items()}


def _moe_config(preset="small", variant="res_moe"):
    cfg = PRESETS[preset]("base").policy
    return dataclasses.replace(cfg, kind="residual_moe", moe=dataclasses.replace(cfg.moe, variant=variant))


def _pair(preset="small", variant="res_moe"):
    """A base tracker and the residual MoE fine-tuned from it (its base frozen where the variant says)."""
    torch.manual_seed(0)
    base = ActorCritic(PRESETS[preset]("base").policy, SHAPES, 69)
    moe = ActorCritic(_moe_config(preset, variant), SHAPES, 69)
    load_base_weights(moe, base.state_dict())
    return base, moe


@pytest.mark.parametrize("preset", ["small", "paper"])
def test_zero_initialised_moe_returns_exactly_the_base_output(preset):
    base, moe = _pair(preset)
    obs = _obs(64)
    a_base, lp_base, v_base, _ = base.act(obs, deterministic=True)
    a_moe, lp_moe, v_moe, aux = moe.act(obs, deterministic=True)
    assert (aux["active_experts"] > 0).any(), "the test needs samples that run experts"
    assert torch.equal(a_base, a_moe) and torch.equal(v_base, v_moe) and torch.equal(lp_base, lp_moe)
    # and the experts start as copies of the base transformer
    for expert in moe.actor.experts:
        for (k, p), q in zip(
            expert.transformer.state_dict().items(), moe.actor.base.transformer.state_dict().values(), strict=True
        ):
            assert torch.equal(p, q), k


def test_running_norm_merges_batches_in_chunks_of_bounded_size():
    """RunningNorm.update sums a batch a chunk of rows at a time: chunked or not, and in two
    batches or one, the statistics are the batch's population mean and variance."""
    from farm_warp.policy.layers import RunningNorm

    g = torch.Generator().manual_seed(0)
    x = torch.randn(64, 7, 5, generator=g) * 3.0 + torch.arange(5.0)  # rows of (5,) values, K = 7 each
    whole, chunked, halves = RunningNorm((5,), eps=0.0), RunningNorm((5,), eps=0.0), RunningNorm((5,), eps=0.0)
    whole.update(x)
    chunked.update(x, chunk_elements=40)  # 8 rows a chunk: 56 chunks
    halves.update(x[:32])
    halves.update(x[32:], chunk_elements=5)
    rows = x.reshape(-1, 5).double()
    for norm in (whole, chunked, halves):
        torch.testing.assert_close(norm.mean.double(), rows.mean(0), rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(norm.var.double(), rows.var(0, unbiased=False), rtol=1e-6, atol=1e-6)
        assert float(norm.count) == rows.shape[0]
    value = RunningNorm(())
    value.update(x.flatten(), chunk_elements=100)
    assert float(value.mean) == pytest.approx(float(x.double().mean()), rel=1e-6)


def test_dynamic_expert_assignment_masks_and_weights():
    p = torch.tensor([[0.5, 0.3, 0.2], [0.1, 0.6, 0.3], [0.2, 0.2, 0.6]])
    active, w = dea_assignment(p)
    assert active.tolist() == [[False, False], [True, False], [True, True]]
    torch.testing.assert_close(w, torch.tensor([[0.5, 0.2], [0.9, 0.3], [0.8, 0.6]]))
    active, w = top1_assignment(p)
    assert active.tolist() == [[False, False], [True, False], [False, True]]
    torch.testing.assert_close(w, p[:, 1:])
    active, _ = top2_assignment(torch.tensor([[0.1, 0.2, 0.7]]))
    assert active.tolist() == [[True, True]]


def _distinct_experts(moe: ActorCritic, seed: int = 1) -> None:
    """Experts that differ from the base and from each other, in their transformers and their
    projections, so that an expert's output, or one expert's weights used for another's, shows."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for expert in moe.actor.experts:
            for p in expert.transformer.parameters():
                p.add_(torch.randn(p.shape, generator=g) * 0.05)
            expert.proj.weight.normal_(0.0, 0.05, generator=g)


@pytest.mark.parametrize(
    "variant, num_experts, rows",
    [("res_moe", 2, 96), ("top1", 2, 96), ("top2", 2, 96), ("res_moe", 1, 96), ("res_moe", 3, 96), ("res_moe", 2, 1)],
)
def test_the_moe_executions_agree_in_actions_and_gradients(variant, num_experts, rows, monkeypatch):
    """The MoE executions (policy/config.py) are the same function: equal actions and equal
    gradients of every trained parameter, with experts of their own and a router that sends rows
    to every expert count; stacked also with its attention in pieces (the large-batch path)."""
    torch.manual_seed(0)
    base = ActorCritic(PRESETS["small"]("base").policy, SHAPES, 69)
    cfg = _moe_config(variant=variant)
    moe = ActorCritic(dataclasses.replace(cfg, moe=dataclasses.replace(cfg.moe, num_experts=num_experts)), SHAPES, 69)
    load_base_weights(moe, base.state_dict())
    _distinct_experts(moe)
    torch.nn.init.normal_(moe.actor.router[-1].weight, std=1.0)
    if rows == 1:  # a lone row that runs every expert
        torch.nn.init.constant_(moe.actor.router[-1].bias[-1:], 50.0)
    obs = moe.normalize(_obs(rows, seed=3))
    results = []
    for execution, attention_batch in (("gather", None), ("dense", None), ("stacked", None), ("stacked", rows)):
        if attention_batch:
            monkeypatch.setattr("farm_warp.policy.tracker.ATTENTION_MAX_BATCH", attention_batch)
        moe.zero_grad(set_to_none=True)
        mean, aux = moe.actor(obs, execution=execution)
        (mean.square().sum() + aux["router_logits"].sum()).backward()
        # an expert that no row needs gets no gradient from gather: 0, as dense gives it
        grads = {
            n: torch.zeros_like(p) if p.grad is None else p.grad.clone()
            for n, p in moe.actor.named_parameters()
            if p.requires_grad
        }
        results.append((mean.detach(), aux["active_experts"], grads))
    (m_gather, k_gather, g_gather) = results[0]
    if rows > 1 and variant != "top2" and num_experts > 1:
        assert len(set(k_gather.tolist())) > 1, "the router must mix the expert counts"
    assert (k_gather > 0).any(), "the test needs rows that run experts"
    for m, k, g in results[1:]:
        assert torch.equal(k_gather, k)
        torch.testing.assert_close(m, m_gather, atol=1e-5, rtol=1e-5)
        assert set(g_gather) == set(g)
        for name in g_gather:
            torch.testing.assert_close(g[name], g_gather[name], atol=1e-5, rtol=1e-4, msg=name)


def test_gathered_experts_no_sample_needs_are_not_computed():
    _, moe = _pair()
    moe.actor.execution = "gather"  # the dense default runs every expert on every row
    calls = []
    for i, expert in enumerate(moe.actor.experts):
        expert.register_forward_hook(lambda m, inp, out, i=i: calls.append((i, inp[0].shape[0])))
    router = moe.actor.router
    last = router[-1]
    with torch.no_grad():  # force the router to pick k = 0 (base only) everywhere
        last.weight.zero_()
        last.bias.copy_(torch.tensor([5.0, 0.0, 0.0]))
    moe.act(_obs(8), deterministic=True)
    assert calls == []
    with torch.no_grad():  # now k = 1 everywhere: expert 1 runs on all rows, expert 2 on none
        last.bias.copy_(torch.tensor([0.0, 5.0, 0.0]))
    moe.act(_obs(8), deterministic=True)
    assert calls == [(0, 8)]


def test_speed_labels_split_a_minibatch_into_tertiles():
    speed = torch.tensor([0.5, 3.0, 1.0, 2.0, 0.1, 5.0])
    assert speed_labels(speed, 3).tolist() == [0, 2, 1, 1, 0, 2]
    assert speed_labels(torch.arange(7.0), 3).tolist() == [0, 0, 0, 1, 1, 2, 2]


def _random_storage(policy, n=16, horizon=4, seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    s = RolloutStorage(horizon, n, SHAPES, 69, torch.device("cpu"), dtype=dtype)
    for _ in range(horizon):
        obs = {k: torch.randn(n, *v, generator=g) for k, v in SHAPES.items()}
        s.add_observation(obs, torch.rand(n, generator=g) * 3)
        actions, logp, value, _ = policy.act(obs, generator=g)
        s.add_transition(
            actions,
            logp,
            value,
            torch.rand(n, generator=g),
            torch.rand(n, generator=g) < 0.1,
            torch.zeros(n, dtype=torch.bool),
        )
    return s


def test_frozen_parameters_get_no_gradient_and_do_not_change():
    _, moe = _pair()
    base = moe.actor.base
    frozen = {
        k: v.clone()
        for k, v in list(base.tokenizer.state_dict().items())
        + [(f"t.{k}", v) for k, v in base.transformer.state_dict().items()]
    }
    learn = {k: v.clone() for k, v in moe.actor.router.state_dict().items()}
    head = {k: v.clone() for k, v in base.head.state_dict().items()}
    proj = moe.actor.experts[0].proj.weight.clone()
    ppo = PPO(moe, PPOConfig(epochs=2, minibatches=2, actor_lr=1e-3), torch.Generator().manual_seed(0))
    stats = ppo.update(_random_storage(moe), torch.zeros(16))
    after = dict(
        list(base.tokenizer.state_dict().items()) + [(f"t.{k}", v) for k, v in base.transformer.state_dict().items()]
    )
    for k, v in frozen.items():
        assert torch.equal(v, after[k]), f"frozen {k} changed"
    for p in list(base.tokenizer.parameters()) + list(base.transformer.parameters()):
        assert p.grad is None and not p.requires_grad
    assert any(not torch.equal(v, moe.actor.router.state_dict()[k]) for k, v in learn.items())
    assert any(not torch.equal(v, base.head.state_dict()[k]) for k, v in head.items())
    assert not torch.equal(proj, moe.actor.experts[0].proj.weight)
    assert stats["router_loss"] > 0


def test_an_update_that_goes_non_finite_raises():
    # The action distribution skips argument validation (it would wait for the GPU), so the
    # update itself must stop a NaN from reaching a checkpoint.
    base, _ = _pair()
    storage = _random_storage(base)
    ppo = PPO(base, PPOConfig(epochs=1, minibatches=2), torch.Generator().manual_seed(0))
    with torch.no_grad():
        base.critic[0].weight[0, 0] = float("nan")
    with pytest.raises(FloatingPointError, match=r"critic_loss.* not finite"):
        ppo.update(storage, torch.zeros(16))


def test_after_farm_updates_the_experts_change_the_actions_they_run_on():
    _, moe = _pair()
    ppo = PPO(moe, PPOConfig(epochs=2, minibatches=2, actor_lr=1e-3), torch.Generator().manual_seed(0))
    for seed in range(3):
        ppo.update(_random_storage(moe, seed=seed), torch.zeros(16))
    obs = _obs(64, seed=7)
    actions, _, _, aux = moe.act(obs, deterministic=True)
    without = copy.deepcopy(moe)
    with torch.no_grad():
        for expert in without.actor.experts:
            expert.proj.weight.zero_()
            expert.proj.bias.zero_()
    plain, _, _, aux_plain = without.act(obs, deterministic=True)
    assert torch.equal(aux["active_experts"], aux_plain["active_experts"])  # the router is not an expert
    active = aux["active_experts"] > 0
    assert active.any() and (~active).any(), "the test needs rows with and without experts"
    assert torch.equal(actions[~active], plain[~active]), "an expert changed a row it does not run on"
    assert (actions[active] - plain[active]).abs().amax(-1).min() > 1e-6, "a running expert changed nothing"


@pytest.mark.parametrize("variant", ["res_moe", "top1"])
def test_active_experts_follow_the_routers_argmax(variant):
    _, moe = _pair(variant=variant)
    with torch.no_grad():
        torch.manual_seed(1)
        moe.actor.router[-1].weight.normal_(0, 5.0)
    obs = _obs(256, seed=3)
    _, _, _, aux = moe.act(obs, deterministic=True)
    k = aux["router_logits"].argmax(-1)
    expected = k if variant == "res_moe" else (k > 0).long()  # DEA: experts 1..k; top-1: expert k alone
    assert torch.equal(aux["active_experts"].long(), expected)
    assert len(set(k.tolist())) == 3, "the random router should pick every count somewhere"


def test_the_speed_aware_router_learns_the_speed_tertiles():
    """On a synthetic batch whose targets carry the reference speed, PPO updates with FARM's
    router loss make the router name each sample's speed tertile well above chance (1/3)."""
    _, moe = _pair()
    g = torch.Generator().manual_seed(0)
    direction = torch.randn(433, generator=g)

    def batch(n, seed):
        gen = torch.Generator().manual_seed(seed)
        obs = {k: torch.randn(n, *v, generator=gen) * 0.3 for k, v in SHAPES.items()}
        speed = torch.rand(n, generator=gen) * 3
        obs["targets"] += speed[:, None, None] * direction
        return obs, speed

    def storage(seed, n=64, horizon=4):
        s = RolloutStorage(horizon, n, SHAPES, 69, torch.device("cpu"))
        for t in range(horizon):
            obs, speed = batch(n, 100 * seed + t)
            s.add_observation(obs, speed)
            actions, logp, value, _ = moe.act(obs, generator=g)
            s.add_transition(
                actions, logp, value, torch.zeros(n), torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool)
            )
        return s

    ppo = PPO(moe, PPOConfig(epochs=2, minibatches=2, actor_lr=1e-3), torch.Generator().manual_seed(0))
    for seed in range(40):
        stats = ppo.update(storage(seed), torch.zeros(64))
    obs, speed = batch(600, 99999)
    _, _, _, aux = moe.act(obs, deterministic=True)
    accuracy = (aux["router_logits"].argmax(-1) == speed_labels(speed, 3)).float().mean()
    assert accuracy > 0.6, f"router accuracy {float(accuracy):.2f} on held-out samples (chance 0.33)"
    assert stats["router_accuracy"] > 0.6


def test_full_moe_trains_the_base_too():
    _, moe = _pair(variant="full_moe")
    before = moe.actor.base.transformer.layers[0].qkv.weight.clone()
    ppo = PPO(moe, PPOConfig(epochs=1, minibatches=1, actor_lr=1e-3), torch.Generator().manual_seed(0))
    ppo.update(_random_storage(moe), torch.zeros(16))
    assert not torch.equal(before, moe.actor.base.transformer.layers[0].qkv.weight)


def test_strict_loading_names_what_does_not_match():
    small = ActorCritic(PRESETS["small"]("base").policy, SHAPES, 69)
    paper_moe = ActorCritic(_moe_config("paper"), SHAPES, 69)
    with pytest.raises(BaseWeightsError, match="shape mismatches"):
        load_base_weights(paper_moe, small.state_dict())
    small_moe = ActorCritic(_moe_config("small"), SHAPES, 69)
    state = small.state_dict()
    missing = dict(state)
    del missing["actor.head.0.weight"]
    with pytest.raises(BaseWeightsError, match=r"missing keys \['actor.base.head.0.weight'\]"):
        load_base_weights(small_moe, missing)
    extra = {**state, "actor.extra.weight": torch.zeros(3)}
    with pytest.raises(BaseWeightsError, match="unexpected keys"):
        load_base_weights(small_moe, extra)
    # a MoE checkpoint is not a base checkpoint
    with pytest.raises(BaseWeightsError, match="unexpected keys"):
        load_base_weights(small_moe, small_moe.state_dict())
    load_base_weights(small_moe, state)  # the right one loads
    # a tracker fine-tuned from a tracker (FARM's fa_only) takes the whole policy
    twin = ActorCritic(PRESETS["small"]("base").policy, SHAPES, 69)
    load_base_weights(twin, state)
    assert all(torch.equal(v, state[k]) for k, v in twin.state_dict().items())


def test_router_cross_entropy_by_hand():
    logits = torch.tensor([[2.0, 0.0, 0.0], [0.0, 1.0, 3.0]])
    labels = torch.tensor([0, 1])
    p0 = math.exp(2) / (math.exp(2) + 2)
    p1 = math.exp(1) / (1 + math.exp(1) + math.exp(3))
    assert math.isclose(float(router_loss(logits, labels)), -(math.log(p0) + math.log(p1)) / 2, rel_tol=1e-6)


def test_the_moe_s_auxiliary_loss_is_the_weighted_router_loss_and_none_without_sar():
    _, moe = _pair()
    obs = moe.normalize(_obs(30, seed=4))
    _, aux = moe.actor(obs)
    speed = torch.rand(30) * 3
    loss, stats = moe.actor.auxiliary_loss(aux, speed)
    expected = router_loss(aux["router_logits"], speed_labels(speed, 3))
    torch.testing.assert_close(loss, moe.cfg.moe.lambda_speed * expected)
    torch.testing.assert_close(stats[0], expected.detach())
    _, no_sar = _pair(variant="no_sar")
    loss, _ = no_sar.actor.auxiliary_loss(no_sar.actor(obs)[1], speed)
    assert float(loss.detach()) == 0.0
    base, _ = _pair()
    loss, stats = base.actor.auxiliary_loss(base.actor(obs)[1], speed)
    assert float(loss) == 0.0 and stats.numel() == 0 and base.actor.routes == 0


@pytest.mark.slow
def test_compiled_minibatch_loss_matches_eager():
    """PPOConfig.compile runs torch.compile on a minibatch's forward, loss and backward: for the
    base (its attention fused and as matmuls) and the residual MoE (its experts dense and
    stacked), the losses, statistics and every gradient match eager to 1e-5. In float64, so that
    a difference means a different computation, not another summation order."""
    _, moe = _pair()
    _distinct_experts(moe)  # else every gradient of the experts' transformers is 0
    stacked = copy.deepcopy(moe)
    stacked.actor.execution = "stacked"
    base = ActorCritic(PRESETS["small"]("base").policy, SHAPES, 69)
    for policy in (base, moe, stacked, _with_attention(base, "matmul")):
        storage = _random_storage(policy, n=32)
        batch, _ = PPO(policy, PPOConfig(minibatches=2), torch.Generator()).prepare(storage, torch.zeros(32))
        frozen, *rest = PPO.minibatch(batch, torch.arange(16))
        double = lambda d: {k: v.double() for k, v in d.items()} if d else None  # noqa: E731
        assert (frozen is None) == (policy.cfg.kind == "tracker"), "the MoE's frozen base comes from prepare"
        inputs = (double(frozen), *(v.double() for v in rest))
        results = []
        for compiled in (False, True):
            twin = copy.deepcopy(policy).double()
            cfg = PPOConfig(minibatches=2, bounds_loss_coef=10.0, compile=compiled)
            loss, stats = PPO(twin, cfg, torch.Generator())._loss(*inputs)
            loss.backward()
            grads = [p.grad for p in twin.parameters() if p.requires_grad]
            assert all(g is not None for g in grads)
            results.append((loss.detach(), stats, grads))
        (loss_e, stats_e, grads_e), (loss_c, stats_c, grads_c) = results
        torch.testing.assert_close(loss_c, loss_e, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(stats_c, stats_e, rtol=1e-5, atol=1e-5)
        for g_c, g_e in zip(grads_c, grads_e, strict=True):
            torch.testing.assert_close(g_c, g_e, rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_compiled_rollout_forward_matches_eager():
    """PPOConfig.compile_rollout compiles the rollout's forward; the noise is still drawn eagerly
    from the run's generator. For the base and a residual MoE whose experts act, the actions,
    log-probabilities, values and extras (the MoE's route among them) match eager to 1e-5 in
    float64, over two calls (the second reuses the compiled graph), and the generator ends in
    the same state."""
    _, moe = _pair()
    with torch.no_grad():  # experts that change the actions, so that their part is compared too
        for expert in moe.actor.experts:
            expert.proj.weight.normal_(0.0, 0.05, generator=torch.Generator().manual_seed(1))
    base = ActorCritic(PRESETS["small"]("base").policy, SHAPES, 69)
    for policy in (base, moe):
        twin = copy.deepcopy(policy).double()
        results = []
        for compiled in (False, True):
            generator = torch.Generator().manual_seed(3)
            ppo = PPO(twin, PPOConfig(compile_rollout=compiled), generator)
            calls = [ppo.act({k: v.double() for k, v in _obs(32, seed=s).items()}) for s in (0, 1)]
            results.append((calls, generator.get_state()))
        (eager, state_e), (compiled, state_c) = results
        assert torch.equal(state_e, state_c)
        for (a_e, lp_e, v_e, aux_e), (a_c, lp_c, v_c, aux_c) in zip(eager, compiled, strict=True):
            for got, want in ((a_c, a_e), (lp_c, lp_e), (v_c, v_e)):
                torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
            assert aux_c.keys() == aux_e.keys()
            for k in aux_e:
                torch.testing.assert_close(aux_c[k], aux_e[k], rtol=1e-5, atol=1e-5)
        if policy is moe:
            assert (eager[0][3]["active_experts"] > 0).any(), "the test needs rows that run experts"


def _reference_update(policy, cfg: PPOConfig, storage, last_values, generator) -> dict[str, float]:
    """PPO.update as first written, kept here as the reference of its arithmetic: every
    minibatch normalises its own raw observations and runs the whole actor."""
    from farm_warp.ppo import losses

    ppo = PPO(policy, cfg, generator)
    advantages, returns = ppo.returns(storage, last_values)
    policy.value_norm.update(returns)
    obs = storage.flat_obs()
    flat = {k: storage.flat(k) for k in ("actions", "log_probs", "labels")}
    adv = losses.normalize_advantages(advantages).flatten()
    ret_n, old_v_n = policy.value_norm(returns).flatten(), policy.value_norm(storage.values).flatten()
    total = adv.shape[0]
    size = ppo.minibatch_size(total)
    sums, count = None, 0
    for _ in range(cfg.epochs):
        order = torch.randperm(total, generator=generator)
        for start in range(0, total - size + 1, size):
            idx = order[start : start + size]
            norm = policy.normalize({k: v[idx] for k, v in obs.items()})
            mean, aux = policy.actor(norm)
            logp = policy.distribution(mean).log_prob(flat["actions"][idx]).sum(-1)
            actor_loss, clip_frac = losses.surrogate_loss(logp, flat["log_probs"][idx], adv[idx], cfg.clip)
            aux_loss, aux_stats = policy.actor.auxiliary_loss(aux, flat["labels"][idx])
            c_loss = losses.value_loss(policy.value(norm), old_v_n[idx], ret_n[idx], cfg.value_clip)
            kl = (flat["log_probs"][idx] - logp).mean()
            ppo.actor_opt.zero_grad(set_to_none=True)
            ppo.critic_opt.zero_grad(set_to_none=True)
            (actor_loss + aux_loss + c_loss).backward()
            torch.nn.utils.clip_grad_norm_(ppo.actor_params, cfg.max_grad_norm)
            torch.nn.utils.clip_grad_norm_(ppo.critic_params, cfg.max_grad_norm)
            ppo.actor_opt.step()
            ppo.critic_opt.step()
            step = torch.cat([torch.stack([actor_loss, c_loss, clip_frac, kl]).detach(), aux_stats])
            sums = step if sums is None else sums + step
            count += 1
    return dict(zip(ppo.stat_names, (sums / count).tolist(), strict=True))


@pytest.mark.parametrize("variant", [None, "res_moe", "full_moe"])
def test_the_update_keeps_the_reference_arithmetic(variant):
    """The update normalises once and reuses a frozen base's outputs (PPO.prepare): on a fixed
    rollout, its statistics and every updated weight agree with the reference update, which
    recomputes both in every minibatch. In float64, so that a difference means another
    computation, not another summation order."""
    base, moe = _pair(variant=variant or "res_moe")
    policy = base if variant is None else moe
    with torch.no_grad():  # trained-looking experts and router, so that the experts' path counts
        for expert in getattr(policy.actor, "experts", []):
            expert.proj.weight.normal_(0, 0.05)
    storage = _random_storage(policy, n=32, horizon=4, dtype=torch.float64)
    cfg = PPOConfig(epochs=2, minibatches=4, actor_lr=1e-3, critic_lr=1e-3)
    runs = []
    for update in ("ppo", "reference"):
        twin = copy.deepcopy(policy).double()
        generator = torch.Generator().manual_seed(7)
        last = torch.zeros(32, dtype=torch.float64)
        if update == "ppo":
            frozen = twin.actor.frozen_features(twin.normalize(storage.flat_obs()))
            assert (frozen is not None) == (variant == "res_moe"), "res_moe's frozen base, the others' none"
            stats = PPO(twin, cfg, generator).update(storage, last)
        else:
            stats = _reference_update(twin, cfg, storage, last, generator)
        runs.append((stats, twin.state_dict()))
    (stats, weights), (ref_stats, ref_weights) = runs
    for k, v in ref_stats.items():
        assert stats[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    moved = 0
    for k, v in ref_weights.items():
        torch.testing.assert_close(weights[k], v, rtol=1e-9, atol=1e-12, msg=k)
        moved += int(not torch.equal(v, policy.state_dict()[k].double()))
    assert moved > 10, "the update should change many tensors, or the comparison tests nothing"


def _with_attention(policy: ActorCritic, how: str) -> ActorCritic:
    """A copy of ``policy`` whose every encoder layer (base and experts) attends ``how``."""
    twin = copy.deepcopy(policy)
    for module in twin.modules():
        if isinstance(module, EncoderLayer):
            module.attention = how
    return twin


@pytest.mark.parametrize("variant", [None, "res_moe"])
def test_the_matmul_attention_keeps_the_update_s_arithmetic(variant):
    """PolicyConfig.attention = "matmul" (the scores in two matmuls and a softmax) is the fused
    kernel's function: on a fixed rollout in float64, the update's statistics and every updated
    weight agree with the fused attention's; the actions agree with stacked experts too, and under
    bf16 autocast to bf16's rounding."""
    base, moe = _pair(variant=variant or "res_moe")
    policy = base if variant is None else moe
    if variant:
        _distinct_experts(policy)
    cfg = dataclasses.replace(policy.cfg, attention="matmul")
    built = ActorCritic(cfg, SHAPES, 69)
    layers = [m for m in built.modules() if isinstance(m, EncoderLayer)]
    assert layers and all(m.attention == "matmul" for m in layers), "the config reaches every layer, experts' too"
    storage = _random_storage(policy, n=32, horizon=4, dtype=torch.float64)
    ppo_cfg = PPOConfig(epochs=2, minibatches=4, actor_lr=1e-3, critic_lr=1e-3)
    runs = []
    for how in ("fused", "matmul"):
        twin = _with_attention(policy, how).double()
        stats = PPO(twin, ppo_cfg, torch.Generator().manual_seed(7)).update(
            storage, torch.zeros(32, dtype=torch.float64)
        )
        runs.append((stats, twin.state_dict()))
    (stats, weights), (m_stats, m_weights) = runs
    for k, v in stats.items():
        assert m_stats[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    for k, v in weights.items():
        torch.testing.assert_close(m_weights[k], v, rtol=1e-9, atol=1e-12, msg=k)
    obs = policy.normalize(_obs(8, seed=5))
    executions = ("dense", "stacked") if variant else (None,)
    for execution in executions:
        kwargs = {"execution": execution} if execution else {}
        fused, matmul = (_with_attention(policy, how).double() for how in ("fused", "matmul"))
        double = {k: v.double() for k, v in obs.items()}
        torch.testing.assert_close(
            matmul.actor(double, **kwargs)[0], fused.actor(double, **kwargs)[0], rtol=1e-10, atol=1e-12
        )
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
            a_fused = _with_attention(policy, "fused").actor(obs, **kwargs)[0]
            a_matmul = _with_attention(policy, "matmul").actor(obs, **kwargs)[0]
        torch.testing.assert_close(a_matmul.float(), a_fused.float(), rtol=0, atol=3e-2)
