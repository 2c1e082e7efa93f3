"""PPO's update without a host read per optimizer step (``ppo.device_update``, off by default).

rsl-rl 5.5's ``PPO.update`` waits for the GPU four times per optimizer step: the adaptive schedule
compares the minibatch KL with Python ``if``s, and three ``.item()`` calls store the logged losses.
At 5 epochs x 4 minibatches that is 80 waits per update; each keeps the host from queueing the next
step's kernels while the GPU runs this one, so the update's time follows the host's latency
(docs/results.md section 3: 0.10-0.24 s per update on one kind of card, 13-26 % of an iteration).

:class:`DevicePPO` runs the same update with

- the learning rate in a 0-d float32 device tensor, moved by the same adaptive rule (the same
  factors 1.5, the same bounds 1e-5 and 1e-2, the same KL thresholds) through ``torch.where``, and
  handed to Adam as a tensor (fused Adam on CUDA: one kernel for every parameter; the single-tensor
  Adam on the CPU, where fused and foreach Adam take no tensor rate);
- the losses summed on the device;

and reads the device once, at the update's end (the losses and the rate, for logging). Everything
else is rsl-rl's update, line for line (``tests/test_ppo_device.py`` checks one update of each against
the other on the same batch). The cases this does not cover (recurrent models, RND, symmetry
augmentation, several GPUs) go to rsl-rl's own update unchanged.

Checkpoints stay rsl-rl's: :meth:`DevicePPO.save` writes the rate as a float and the optimizer in its
plain form, so a checkpoint of either update resumes with either.
"""

from __future__ import annotations

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from torch import nn

__all__ = ["CapturedPPO", "DevicePPO"]

_LR_MIN, _LR_MAX = 1e-5, 1e-2  # rsl-rl 5.5's adaptive schedule bounds


class DevicePPO(PPO):
    """rsl-rl's PPO with the update's per-step host reads taken out (see the module docstring)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if not isinstance(self.optimizer, torch.optim.Adam) or isinstance(self.optimizer, torch.optim.AdamW):
            raise ValueError(f"ppo.device_update needs rsl-rl's Adam optimizer, got {type(self.optimizer).__name__}")
        self.covered = not (self.rnd or self.symmetry or self.is_multi_gpu
                            or self.actor.is_recurrent or self.critic.is_recurrent)
        if self.covered:
            self._use_device_rate()

    # ------------------------------------------------------------------ the rate on the device
    def _use_device_rate(self) -> None:
        """Adam's rate as a device tensor (fused Adam on CUDA); the optimizer's state moved to match."""
        dev = torch.device(self.device)
        fused = dev.type == "cuda"
        # float32: what fused Adam's CUDA kernel reads a tensor rate as (rsl-rl's float rate is a float64:
        # the two differ by < 1e-7 relative)
        self._lr = torch.tensor(float(self.learning_rate), dtype=torch.float32, device=dev)
        for group in self.optimizer.param_groups:
            group["lr"] = self._lr
            group["fused"], group["foreach"], group["capturable"] = fused, False, False
            for p in group["params"]:
                state = self.optimizer.state.get(p, {})
                if "step" in state:  # a resumed optimizer: fused Adam keeps its step count beside the parameter
                    state["step"] = state["step"].to(dtype=torch.float32, device=p.device if fused else "cpu")
        if fused:
            self.optimizer._step_supports_amp_scaling = True  # what Adam's constructor sets for fused=True

    def save(self) -> dict:
        saved = super().save()
        if self.covered:  # rsl-rl's plain form: a float rate, no fused flag, the step counts on the host
            # new dicts around the live moment tensors (state_dict() copies the groups, not the state)
            opt = saved["optimizer_state_dict"]
            groups = [{**g, "lr": float(g["lr"]), "fused": None, "foreach": None, "capturable": False}
                      for g in opt["param_groups"]]
            state = {k: {**v, "step": v["step"].detach().to("cpu", torch.float32)} if "step" in v else v
                     for k, v in opt["state"].items()}
            saved["optimizer_state_dict"] = {**opt, "param_groups": groups, "state": state}
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        out = super().load(loaded_dict, load_cfg, strict)
        if self.covered:
            self.learning_rate = float(self.optimizer.param_groups[0]["lr"])
            self._use_device_rate()
        return out

    # ------------------------------------------------------------------ the update
    def _step(self, batch, sums: torch.Tensor) -> None:
        """One optimizer step of rsl-rl 5.5.1's update on ``batch``, its losses added to ``sums`` (value,
        surrogate, entropy), the adaptive rate moved on the device. The gradients must be zero (or None)."""
        dev = torch.device(self.device)
        adaptive = self.desired_kl is not None and self.schedule == "adaptive"
        lr = self._lr
        original_batch_size = batch.observations.batch_size[0]
        if self.normalize_advantage_per_mini_batch:
            with torch.no_grad():
                batch.advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
        with torch.amp.autocast(device_type=dev.type, enabled=self.use_mixed_precision, dtype=torch.bfloat16):
            self._actor_distribution(batch)
            actions_log_prob = self.actor.get_output_log_prob(batch.actions)
            values = self.critic(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[1])
            distribution_params = tuple(p[:original_batch_size] for p in self.actor.output_distribution_params)
            entropy = self.actor.output_entropy[:original_batch_size]
            if adaptive:
                with torch.inference_mode():
                    kl_mean = torch.mean(self.actor.get_kl_divergence(batch.old_distribution_params,
                                                                      distribution_params))
                    down = torch.clamp(lr / 1.5, min=_LR_MIN)
                    up = torch.clamp(lr * 1.5, max=_LR_MAX)
                    new = torch.where(kl_mean > self.desired_kl * 2.0, down,
                                      torch.where((kl_mean < self.desired_kl / 2.0) & (kl_mean > 0.0), up, lr))
                lr.copy_(new)  # every parameter group holds this tensor
            ratio = torch.exp(actions_log_prob - torch.squeeze(batch.old_actions_log_prob))
            surrogate = -torch.squeeze(batch.advantages) * ratio
            surrogate_clipped = -torch.squeeze(batch.advantages) * torch.clamp(
                ratio, 1.0 - self.clip_param, 1.0 + self.clip_param)
            surrogate_loss = torch.max(surrogate, surrogate_clipped).mean()
            if self.use_clipped_value_loss:
                value_clipped = batch.values + (values - batch.values).clamp(-self.clip_param, self.clip_param)
                value_losses = (values - batch.returns).pow(2)
                value_losses_clipped = (value_clipped - batch.returns).pow(2)
                value_loss = torch.max(value_losses, value_losses_clipped).mean()
            else:
                value_loss = (batch.returns - values).pow(2).mean()
            loss = surrogate_loss + self.value_loss_coef * value_loss - self.entropy_coef * entropy.mean()
        loss.backward()
        nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
        nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
        self.optimizer.step()
        sums.add_(torch.stack([value_loss.detach(), surrogate_loss.detach(), entropy.detach().mean()]).double())

    def _actor_distribution(self, batch) -> None:
        """rsl-rl's ``self.actor(..., stochastic_output=True)``: the actor's distribution on ``batch``, and the
        action sample rsl-rl draws and discards with it (so the random stream stays rsl-rl's)."""
        self.actor(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[0], stochastic_output=True)

    def update(self) -> dict[str, float]:
        """rsl-rl 5.5.1's ``PPO.update`` for feed-forward models without RND or symmetry, on one GPU,
        with one host read at the end instead of four per optimizer step."""
        if not self.covered:
            return super().update()
        dev = torch.device(self.device)
        sums = torch.zeros(3, dtype=torch.float64, device=dev)  # value, surrogate, entropy
        for batch in self.storage.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs):
            self.optimizer.zero_grad()
            self._step(batch, sums)

        return self._finish(sums)

    def _finish(self, sums: torch.Tensor) -> dict[str, float]:
        """The update's end: the normalizers updated on the rollout, the one host read (losses and rate)."""
        obs = self.storage.observations.flatten(0, 1)
        self.actor.update_normalization(obs)
        self.critic.update_normalization(obs)
        num_updates = self.num_learning_epochs * self.num_mini_batches
        value, surrogate, entropy_mean, rate = torch.cat([sums / num_updates, self._lr.reshape(1)]).tolist()
        self.learning_rate = rate
        self.storage.clear()
        return {"value": value, "surrogate": surrogate, "entropy": entropy_mean}


class _Batch:
    """A minibatch in the shape :meth:`DevicePPO._step` reads (rsl-rl's ``RolloutStorage.Batch`` fields)."""

    masks = None
    hidden_states = (None, None)

    def __init__(self, **fields):
        self.__dict__.update(fields)


class CapturedPPO(DevicePPO):
    """:class:`DevicePPO` with each optimizer step replayed from one CUDA graph (``ppo.capture_update``).

    At 5 epochs x 4 minibatches an update is 20 optimizer steps of some hundred small kernels each, and
    on the GPU its time follows the number of steps, not the samples they cover (docs/measurements.md:
    two minibatches halve it): the host launching kernels is the bound. Here the step (forward, loss,
    backward, gradient clipping, fused Adam with the rate on the device, the adaptive rate) is captured
    once into a CUDA graph and replayed for every minibatch, one launch each.

    What a replay reads must stay where the capture found it, so

    - each update first copies the rollout (observations, actions, values, returns, advantages, log
      probabilities, old distribution parameters) into buffers of its own, allocated once, and a
      minibatch is the replay gathering rows of those by an index buffer the host fills (one device
      copy); the minibatch order is rsl-rl's (one ``randperm`` per update, the same split every epoch);
    - the observation normalizers' ``_std``, which rsl-rl's ``EmpiricalNormalization.update`` rebinds
      to a new tensor, is copied back into the captured one after every update;
    - Adam runs fused and ``capturable`` (its step counts on the device);
    - the step sets the actor's distribution without the action sample rsl-rl draws and discards:
      ``torch.normal`` checks ``std >= 0`` with a host read, which a capture cannot hold (the H100 run of
      2026-12-24 failed there). The update's weights are rsl-rl's; the random stream after it is not.

    The first update runs its first ``WARMUP`` steps eagerly on a side stream (as CUDA graph capture
    requires), captures the next one and replays from there; a change of the rollout's size recaptures.
    On the CPU there is nothing to capture and the same buffered step runs eagerly
    (``tests/test_ppo_device.py`` checks it against rsl-rl's update). Checkpoints are DevicePPO's.
    """

    WARMUP = 3

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.covered and (self.normalize_advantage_per_mini_batch or self.use_mixed_precision):
            raise ValueError("ppo.capture_update covers rsl-rl's update without per-minibatch advantage "
                             "normalization and without mixed precision")
        if self.covered and not (isinstance(self.actor, MLPModel) and type(self.actor).forward is MLPModel.forward
                                 and self.actor.distribution is not None):
            raise ValueError("ppo.capture_update covers rsl-rl's MLPModel actor with a distribution, "
                             f"not {type(self.actor).__name__}")
        self._graph = None
        self._buffers = None
        self._warm = 0
        self._side = None

    def _release_autograd_graph(self) -> None:
        """Drop the last eager step's autograd graph, which the actor's distribution keeps alive through its
        mean. Alive, it keeps the parameters' gradient accumulators of the stream that step ran on, and
        torch warns that a backward on another stream (the next warm-up step's, the capture's) then
        synchronizes with it, which can break a capture; the next step sets a new distribution."""
        dist = self.actor.distribution
        if getattr(dist, "_distribution", None) is not None:
            dist._distribution = None

    def _actor_distribution(self, batch) -> None:
        """MLPModel's forward up to its distribution, without the discarded sample (see the class)."""
        actor = self.actor
        actor.distribution.update(actor.mlp(actor.get_latent(batch.observations, batch.masks, batch.hidden_states[0])))

    def _use_device_rate(self) -> None:
        super()._use_device_rate()
        if torch.device(self.device).type == "cuda":
            for group in self.optimizer.param_groups:
                group["capturable"] = True
        self._graph, self._warm = None, 0  # a new rate tensor, a loaded optimizer state: capture again

    def _fill_buffers(self) -> None:
        st = self.storage
        obs = st.observations.flatten(0, 1)
        src = {"obs": {k: obs[k] for k in obs.keys()}, "actions": st.actions.flatten(0, 1),
               "values": st.values.flatten(0, 1), "returns": st.returns.flatten(0, 1),
               "advantages": st.advantages.flatten(0, 1), "old_log_prob": st.actions_log_prob.flatten(0, 1),
               "old_params": [p.flatten(0, 1) for p in st.distribution_params]}
        n = src["actions"].shape[0]
        mb = n // self.num_mini_batches
        b = self._buffers
        if b is None or b["n"] != n:
            self._graph, self._warm = None, 0
            b = self._buffers = {
                "n": n, "mb": mb, "idx": torch.zeros(mb, dtype=torch.long, device=src["actions"].device),
                "obs": {k: v.clone() for k, v in src["obs"].items()},
                **{k: src[k].clone() for k in ("actions", "values", "returns", "advantages", "old_log_prob")},
                "old_params": [p.clone() for p in src["old_params"]],
                "sums": torch.zeros(3, dtype=torch.float64, device=src["actions"].device),
                # the rate of each optimizer step, written by the step itself (Python hooks do not run in replays)
                "rates": torch.zeros(self.num_learning_epochs * self.num_mini_batches, dtype=torch.float32,
                                     device=src["actions"].device),
                "k": torch.zeros(1, dtype=torch.long, device=src["actions"].device)}
            return
        for k, v in src["obs"].items():
            b["obs"][k].copy_(v)
        for k in ("actions", "values", "returns", "advantages", "old_log_prob"):
            b[k].copy_(src[k])
        for dst, p in zip(b["old_params"], src["old_params"]):
            dst.copy_(p)

    def _buffered_step(self) -> None:
        """The step on the rows ``idx`` of the update's buffers: what the graph holds."""
        from tensordict import TensorDict

        b, idx = self._buffers, self._buffers["idx"]
        batch = _Batch(observations=TensorDict({k: v[idx] for k, v in b["obs"].items()}, batch_size=[b["mb"]]),
                       actions=b["actions"][idx], values=b["values"][idx], returns=b["returns"][idx],
                       advantages=b["advantages"][idx], old_actions_log_prob=b["old_log_prob"][idx],
                       old_distribution_params=tuple(p[idx] for p in b["old_params"]))
        self._step(batch, b["sums"])
        b["rates"].index_copy_(0, b["k"], self._lr.reshape(1))
        b["k"].add_(1)

    def step_rates(self) -> torch.Tensor:
        """The learning rate of each optimizer step of the latest update (a device tensor), for
        :class:`robotmover.train.runner.UpdateWatch`: its optimizer hook does not see graph replays."""
        return self._buffers["rates"]

    def _normalizers(self) -> list:
        return [m.obs_normalizer for m in (self.actor, self.critic) if hasattr(getattr(m, "obs_normalizer", None), "_std")]

    def _minibatch(self) -> None:
        if self._graph is not None:
            self._graph.replay()
            return
        if torch.device(self.device).type != "cuda":
            self.optimizer.zero_grad()
            self._buffered_step()
            return
        cur = torch.cuda.current_stream()
        self._release_autograd_graph()  # before every warm-up step and the capture
        if self._warm < self.WARMUP:  # eager steps on a side stream before the capture (CUDA graphs' rule)
            if self._side is None:
                self._side = torch.cuda.Stream()  # one for all warm-up steps, as torch's whole-network example
            self._side.wait_stream(cur)
            with torch.cuda.stream(self._side):
                self.optimizer.zero_grad(set_to_none=True)
                self._buffered_step()
            cur.wait_stream(self._side)
            self._warm += 1
            return
        self.optimizer.zero_grad(set_to_none=True)  # the capture's backward allocates the gradients it replays into
        self._captured_std = [n._std for n in self._normalizers()]
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph):
            self._buffered_step()
        self._graph = graph
        graph.replay()  # the capture recorded the step, it did not run it

    def update(self) -> dict[str, float]:
        """rsl-rl 5.5.1's ``PPO.update`` (as :meth:`DevicePPO.update`), each optimizer step one graph replay."""
        if not self.covered:
            return super().update()
        self._fill_buffers()
        b = self._buffers
        b["sums"].zero_()
        b["k"].zero_()
        mb = b["mb"]
        indices = torch.randperm(self.num_mini_batches * mb, requires_grad=False, device=self.device)  # rsl-rl's order
        for _ in range(self.num_learning_epochs):
            for i in range(self.num_mini_batches):
                b["idx"].copy_(indices[i * mb:(i + 1) * mb])
                self._minibatch()
        out = self._finish(b["sums"])
        if self._graph is not None:  # the graph reads the normalizers' std where the capture found it
            for norm, captured in zip(self._normalizers(), self._captured_std):
                if norm._std is not captured:
                    captured.copy_(norm._std)
                    norm._std = captured
        return out
