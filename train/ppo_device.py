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
from torch import nn

__all__ = ["DevicePPO"]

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
            self.actor(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[0],
                       stochastic_output=True)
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
