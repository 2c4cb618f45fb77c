"""DrQ-SAC: soft actor-critic on visuo-tactile images with random-shift augmentation.

One update (:meth:`DrQSACAgent.update`):

1. both images of ``obs`` and ``next_obs`` (the ``vision_key`` and ``tactile_key`` observations
   of the config) are randomly shifted (independent offsets per image key and per sample,
   integer shifts on the uint8 pixels; all frames of a frame stack move together);
2. critic target ``y = R + discount * (min(Q'_1, Q'_2)(s', a') - alpha log pi(a'|s'))`` with
   ``a' ~ pi(.|s')``; the state is ``[embedding, proprio]`` and ``s'`` comes from the target
   encoder (for the actor too, unless ``next_action_from_target`` is off: then the actor sees
   the online encoder's ``s'``, one more encoder pass);
3. critic loss ``0.5 * sum_i (Q_i(s, a) - y)^2`` trains the twin Q heads *and* the encoder;
4. actor loss ``alpha log pi(a|s) - min Q(s, a)`` on the *detached* embedding of step 3 (the
   encoder is trained by the critic only, so its forward is reused instead of recomputed);
5. temperature loss ``alpha * (-log pi - target_entropy)``; then the target encoder and target
   Q heads move towards the online ones by EMA with rate ``tau``.

With ``TrainConfig.precision`` ``"bf16"`` (or ``"auto"`` on hardware with native bfloat16) the
encoder forwards run under bfloat16 autocast; the embedding is cast back to float32 before the
heads, and all weights, gradients, optimiser states and losses stay float32. Proprio enters the
state mapped onto [-1, 1] on every dimension whose space is bounded (``proprio_scaling``).

Images reach the encoder as uint8 (float ones quantised over their space's bounds, see
:func:`agents.replay.uint8_bounds`); the encoder's ``seg_max_label`` and ``tactile_max_value``
come from the spaces (:func:`image_max_value`: labels ``Box(0, 2)`` -> /2, RGB -> /255) unless
``encoder_kwargs`` sets them. Frame stacks ``(k, C, S, S)`` are folded into ``k * C`` channels.

All randomness inside the agent (augmentation, action sampling) comes from its own
``torch.Generator``, so a checkpoint that stores it resumes the same run.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any, cast

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import Tensor, nn

from agents.augment import random_shift
from agents.config import (
    TrainConfig,
    parse_schedule,
    resolve_device,
    resolve_precision,
    schedule_value,
)
from agents.replay import Batch, to_uint8_image, uint8_bounds

__all__ = ["Actor", "DrQSACAgent", "TwinQ", "image_max_value", "mlp"]


def mlp(in_dim: int, hidden_dim: int, out_dim: int, depth: int) -> nn.Sequential:
    """``depth`` hidden ReLU layers of width ``hidden_dim``, then a linear output."""
    layers: list[nn.Module] = []
    dim = in_dim
    for _ in range(depth):
        layers += [nn.Linear(dim, hidden_dim), nn.ReLU(inplace=True)]
        dim = hidden_dim
    layers.append(nn.Linear(dim, out_dim))
    return nn.Sequential(*layers)


def _orthogonal_init(module: nn.Module) -> None:
    # Orthogonal weights and zero biases: the usual SAC/DrQ initialisation of the MLP heads.
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight)
        nn.init.zeros_(module.bias)


class TwinQ(nn.Module):
    """Two independent Q heads on ``[state, action]``."""

    def __init__(self, state_dim: int, action_dim: int, hidden_dim: int, depth: int) -> None:
        super().__init__()
        self.q1 = mlp(state_dim + action_dim, hidden_dim, 1, depth)
        self.q2 = mlp(state_dim + action_dim, hidden_dim, 1, depth)
        self.apply(_orthogonal_init)

    def forward(self, state: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat((state, action), dim=1)
        return self.q1(x).squeeze(1), self.q2(x).squeeze(1)


class Actor(nn.Module):
    """Tanh-squashed Gaussian policy; log-std is squashed into ``[log_std_min, log_std_max]``."""

    def __init__(
        self,
        state_dim: int,
        action_dim: int,
        hidden_dim: int,
        depth: int,
        log_std_min: float = -10.0,
        log_std_max: float = 2.0,
    ) -> None:
        super().__init__()
        self.net = mlp(state_dim, hidden_dim, 2 * action_dim, depth)
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        self.apply(_orthogonal_init)

    def forward(self, state: Tensor, log_std_max: float | None = None) -> tuple[Tensor, Tensor]:
        """Mean and log-std of the pre-tanh Gaussian (``log_std_max`` overrides the upper
        bound, e.g. with a decaying noise cap)."""
        mu, raw = self.net(state).chunk(2, dim=1)
        high = self.log_std_max if log_std_max is None else log_std_max
        # A smooth bound (tanh) rather than a clamp keeps gradients alive at the limits.
        log_std = self.log_std_min + 0.5 * (high - self.log_std_min) * (torch.tanh(raw) + 1.0)
        return mu, log_std

    def sample(
        self,
        state: Tensor,
        generator: torch.Generator | None,
        log_std_max: float | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Reparameterised action in (-1, 1) and its log-probability (B,)."""
        mu, log_std = self(state, log_std_max)
        eps = torch.randn(mu.shape, device=mu.device, dtype=mu.dtype, generator=generator)
        u = mu + eps * log_std.exp()
        # log N(u; mu, std) minus the tanh Jacobian log(1 - tanh(u)^2), written stably.
        log_prob = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = log_prob - 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
        return torch.tanh(u), log_prob.sum(dim=1)


class DrQSACAgent:
    """DrQ-SAC on a Dict observation with a vision image, a tactile image and a proprio vector,
    read from the keys ``config.vision_key``, ``config.tactile_key`` and ``config.proprio_key``
    (by default ``segmentation``, ``tactile`` and ``proprio``).

    ``update`` returns the keys of :attr:`METRICS` (actor/alpha/entropy only on updates that
    step the actor, see ``TrainConfig.actor_update_every``).

    Args:
        obs_space: the environment's observation space (checked against ``config``).
        action_space: a bounded Box; the policy acts in [-1, 1] and is rescaled to its bounds.
        config: the training configuration (network, optimiser and SAC fields are used).
        device: torch device; defaults to ``config.device`` (``"auto"`` picks cuda if present).
    """

    METRICS: tuple[str, ...] = (
        "critic_loss",
        "actor_loss",
        "alpha",
        "alpha_loss",
        "entropy",
        "q_mean",
        "target_q_mean",
        "batch_reward",
    )

    def __init__(
        self,
        obs_space: spaces.Dict,
        action_space: spaces.Box,
        config: TrainConfig,
        device: str | torch.device | None = None,
    ) -> None:
        from encoders import make_encoder  # deferred: keeps `import agents` light

        self.config = config
        self.device = torch.device(resolve_device(str(device or config.device)))
        seg_channels, tac_channels, proprio_dim = _check_spaces(obs_space, action_space, config)
        self.vision_key, self.tactile_key = config.vision_key, config.tactile_key
        self.proprio_key = config.proprio_key
        #: The image keys the agent reads (uint8 in the replay, see ReplayBuffer image_keys).
        self.image_keys: tuple[str, ...] = tuple(dict.fromkeys((self.vision_key, self.tactile_key)))
        # _check_spaces has verified that these keys are Boxes.
        boxes = {k: cast(spaces.Box, obs_space[k]) for k in (*self.image_keys, self.proprio_key)}
        self._image_bounds = {k: uint8_bounds(boxes[k]) for k in self.image_keys}
        self._image_ndim = {k: len(boxes[k].shape) for k in self.image_keys}
        self.action_dim = int(np.prod(action_space.shape))
        self._action_low = np.asarray(action_space.low, dtype=np.float32).reshape(-1)
        self._action_high = np.asarray(action_space.high, dtype=np.float32).reshape(-1)
        self._action_shape = action_space.shape

        torch.manual_seed(config.seed)  # network initialisation
        normalisation = {
            "seg_max_label": image_max_value(boxes[self.vision_key]),
            "tactile_max_value": image_max_value(boxes[self.tactile_key]),
        }
        self.encoder = make_encoder(
            config.encoder,
            seg_channels=seg_channels,
            tactile_channels=tac_channels,
            image_size=config.image_size,
            embed_dim=config.embed_dim,
            **{**normalisation, **config.encoder_kwargs},
        ).to(self.device)
        if config.channels_last:
            # Conv weights in NHWC make oneDNN/cuDNN pick their faster NHWC kernels (measured
            # 10-25 % per update on CPU); values and checkpoints are unaffected.
            self.encoder.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.encoder_dtype = resolve_precision(config.precision, self.device)
        self._proprio_offset, self._proprio_scale = _proprio_affine(
            boxes[self.proprio_key], config.proprio_scaling, self.device
        )
        state_dim = self.encoder.out_dim + proprio_dim
        self.critic = TwinQ(state_dim, self.action_dim, config.hidden_dim, config.hidden_depth)
        self.actor = Actor(
            state_dim,
            self.action_dim,
            config.hidden_dim,
            config.hidden_depth,
            config.log_std_min,
            config.log_std_max,
        )
        self.critic.to(self.device)
        self.actor.to(self.device)
        self.encoder_target = copy.deepcopy(self.encoder).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(
            math.log(config.init_temperature), device=self.device, requires_grad=True
        )
        self.target_entropy = (
            float(config.target_entropy)
            if config.target_entropy is not None
            else -float(self.action_dim)
        )
        # Fused AdamW: one kernel per step instead of ~10 small ops per tensor (a large share
        # of a CPU update at small batch sizes); same maths, deterministic.
        self.critic_opt = torch.optim.AdamW(
            [*self.encoder.parameters(), *self.critic.parameters()],
            lr=config.lr,
            weight_decay=config.weight_decay,
            fused=True,
        )
        self.actor_opt = torch.optim.AdamW(
            self.actor.parameters(), lr=config.lr, weight_decay=config.weight_decay, fused=True
        )
        # No decay on the temperature: decay would drag log(alpha) towards 0, i.e. alpha to 1.
        self.alpha_opt = torch.optim.AdamW(
            [self.log_alpha], lr=config.alpha_lr, weight_decay=0.0, fused=True
        )
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(config.seed)
        self.num_updates = 0
        self._std_cap = (
            parse_schedule(config.std_cap_schedule, "std_cap_schedule")
            if config.std_cap_schedule
            else None
        )
        #: The env step the noise cap is read at; the trainer sets it before acting and
        #: updating (it is the trainer's step, so a resumed run sets the same values).
        self.env_step = 0
        # EMA pairs (parameters and float buffers such as norm statistics, if any).
        self._online = _float_tensors(self.encoder, self.critic)
        self._target = _float_tensors(self.encoder_target, self.critic_target)

    # --- acting --------------------------------------------------------------------------------

    def log_std_cap(self) -> float | None:
        """The actor's log-std upper bound at :attr:`env_step` under ``std_cap_schedule``
        (none without a schedule: the actor's own ``log_std_max``)."""
        if self._std_cap is None:
            return None
        cap = math.log(schedule_value(self._std_cap, self.env_step))
        return min(cap, self.config.log_std_max)

    @property
    def alpha(self) -> float:
        """Current entropy temperature."""
        return float(self.log_alpha.exp())

    @torch.inference_mode()
    def act(self, obs: Mapping[str, Any], eval: bool = False) -> np.ndarray:
        """Action for one observation (or a batch with a leading axis), scaled to the space.

        ``eval=True`` returns the deterministic ``tanh(mean)``; otherwise a policy sample.
        """
        batched = np.ndim(obs[self.vision_key]) == self._image_ndim[self.vision_key] + 1
        seg, tac = (self._image_batch(obs[k], k) for k in (self.vision_key, self.tactile_key))
        proprio = np.asarray(obs[self.proprio_key], dtype=np.float32)
        proprio = proprio.reshape(len(seg), -1)
        state = self._state(
            self.encoder,
            torch.from_numpy(seg).to(self.device),
            torch.from_numpy(tac).to(self.device),
            torch.from_numpy(proprio).to(self.device),
        )
        if eval:
            action = torch.tanh(self.actor(state)[0])
        else:
            action = self.actor.sample(state, self.generator, self.log_std_cap())[0]
        a = action.cpu().numpy()
        a = self._action_low + 0.5 * (a + 1.0) * (self._action_high - self._action_low)
        return a if batched else a[0].reshape(self._action_shape)

    # --- learning ------------------------------------------------------------------------------

    def update(self, batch: Batch) -> dict[str, float]:
        """One critic, actor, temperature and target update on ``batch``; returns metrics."""
        cfg = self.config
        dev = self.device
        obs, nxt = self._to_device(batch.obs), self._to_device(batch.next_obs)
        # Actions are stored in env units; the critic sees them in the policy's [-1, 1].
        action = torch.from_numpy(self._to_unit(batch.action)).to(dev)
        reward = torch.from_numpy(batch.reward).to(dev)
        discount = torch.from_numpy(batch.discount).to(dev)
        vis_key, tac_key, pro_key = self.vision_key, self.tactile_key, self.proprio_key
        seg, tac = self._augment(obs[vis_key]), self._augment(obs[tac_key])
        nseg, ntac = self._augment(nxt[vis_key]), self._augment(nxt[tac_key])
        alpha = self.log_alpha.detach().exp()
        cap = self.log_std_cap()

        with torch.no_grad():
            target_state = self._state(self.encoder_target, nseg, ntac, nxt[pro_key])
            if cfg.next_action_from_target:
                next_state = target_state  # the whole target from the target networks
            else:
                next_state = self._state(self.encoder, nseg, ntac, nxt[pro_key])
            next_action, next_logp = self.actor.sample(next_state, self.generator, cap)
            tq1, tq2 = self.critic_target(target_state, next_action)
            target = reward + discount * (torch.min(tq1, tq2) - alpha * next_logp)

        state = self._state(self.encoder, seg, tac, obs[pro_key])
        q1, q2 = self.critic(state, action)
        critic_loss = 0.5 * (F.mse_loss(q1, target) + F.mse_loss(q2, target))
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        metrics = {
            "critic_loss": critic_loss.detach(),
            "q_mean": 0.5 * (q1.detach().mean() + q2.detach().mean()),
            "target_q_mean": target.mean(),
        }
        if self.num_updates % cfg.actor_update_every == 0:
            metrics.update(self._update_actor_and_alpha(state.detach(), cap))
        if self.num_updates % cfg.target_update_every == 0:
            self._update_targets()
        self.num_updates += 1
        metrics["alpha"] = self.log_alpha.detach().exp()
        # One host transfer for all metrics (a sync per .item() would stall a GPU).
        values = torch.stack([v.float() for v in metrics.values()]).cpu().tolist()
        out = dict(zip(metrics, values, strict=True))
        out["batch_reward"] = float(batch.step_reward.mean())  # paper's "batch reward"
        return out

    def _update_actor_and_alpha(self, state: Tensor, cap: float | None = None) -> dict[str, Tensor]:
        action, logp = self.actor.sample(state, self.generator, cap)
        # The critic is a fixed function here: skip its weight gradients (they'd be discarded).
        self.critic.requires_grad_(False)
        q1, q2 = self.critic(state, action)
        self.critic.requires_grad_(True)
        actor_loss = (self.log_alpha.detach().exp() * logp - torch.min(q1, q2)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()

        entropy = -logp.detach()
        alpha_loss = (self.log_alpha.exp() * (entropy - self.target_entropy)).mean()
        if self.config.learn_temperature:
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()
        return {
            "actor_loss": actor_loss.detach(),
            "alpha_loss": alpha_loss.detach(),
            "entropy": entropy.mean(),
        }

    @torch.no_grad()
    def _update_targets(self) -> None:
        torch._foreach_lerp_(self._target, self._online, self.config.tau)

    def _image_batch(self, x: Any, key: str) -> np.ndarray:
        """An observation's image as a uint8 ``(B, channels, S, S)`` batch (stacks folded)."""
        x = _as_batch(to_uint8_image(x, self._image_bounds[key]), self._image_ndim[key] + 1)
        return x if x.ndim == 4 else x.reshape(len(x), -1, *x.shape[-2:])

    def _to_device(self, arrays: Mapping[str, np.ndarray]) -> dict[str, Tensor]:
        """The batch arrays the agent reads, on its device; images uint8 with stacks folded."""
        out = {}
        for key in (*self.image_keys, self.proprio_key):
            x = arrays[key]
            if key in self._image_bounds:
                # A replay that kept a float image (one not in its image_keys) is quantised here
                # as the replay would have done it; uint8 arrays pass through.
                x = to_uint8_image(x, self._image_bounds[key])
            tensor = torch.from_numpy(x).to(self.device, non_blocking=True)
            out[key] = tensor.flatten(1, 2) if key in self._image_bounds and x.ndim == 5 else tensor
        return out

    def _augment(self, images: Tensor) -> Tensor:
        return random_shift(images, self.config.pad, self.generator)

    def _state(self, encoder: nn.Module, seg: Tensor, tac: Tensor, proprio: Tensor) -> Tensor:
        """``[embedding, proprio]``; only the encoder runs in ``encoder_dtype``."""
        low_precision = self.encoder_dtype != torch.float32
        with torch.autocast(self.device.type, self.encoder_dtype, enabled=low_precision):
            embedding = encoder(seg, tac)
        proprio = (proprio.flatten(1).float() - self._proprio_offset) * self._proprio_scale
        return torch.cat((embedding.float(), proprio), dim=1)

    def _to_unit(self, action: np.ndarray) -> np.ndarray:
        span = self._action_high - self._action_low
        return (2.0 * (action - self._action_low) / span - 1.0).astype(np.float32)

    # --- persistence ---------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Tensors and primitives only, so it loads with ``torch.load(weights_only=True)``."""
        return {
            "encoder": self.encoder.state_dict(),
            "encoder_target": self.encoder_target.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor": self.actor.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "critic_opt": self.critic_opt.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "generator": self.generator.get_state(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output (raises ``ValueError`` on a mismatching layout)."""
        try:
            self.encoder.load_state_dict(state["encoder"])
            self.encoder_target.load_state_dict(state["encoder_target"])
            self.critic.load_state_dict(state["critic"])
            self.critic_target.load_state_dict(state["critic_target"])
            self.actor.load_state_dict(state["actor"])
            self.critic_opt.load_state_dict(state["critic_opt"])
            self.actor_opt.load_state_dict(state["actor_opt"])
            self.alpha_opt.load_state_dict(state["alpha_opt"])
        except (KeyError, RuntimeError, ValueError) as exc:
            raise ValueError(f"agent state does not match this agent's networks: {exc}") from exc
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.generator.set_state(state["generator"])
        self.num_updates = int(state["num_updates"])


def _float_tensors(*modules: nn.Module) -> list[Tensor]:
    out: list[Tensor] = []
    for m in modules:
        out += [t for t in (*m.parameters(), *m.buffers()) if t.is_floating_point()]
    return out


def _as_batch(x: np.ndarray, ndim: int) -> np.ndarray:
    x = np.ascontiguousarray(x)
    return x[None] if x.ndim == ndim - 1 else x


def _proprio_affine(space: spaces.Box, scaling: str, device: torch.device) -> tuple[Tensor, Tensor]:
    """``(offset, scale)`` with ``(x - offset) * scale`` in [-1, 1] on finite-bounded dims."""
    low = np.asarray(space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(space.high, dtype=np.float64).reshape(-1)
    offset, scale = np.zeros_like(low), np.ones_like(low)
    if scaling == "bounds":
        finite = np.isfinite(low) & np.isfinite(high) & (high > low)
        offset[finite] = 0.5 * (high[finite] + low[finite])
        scale[finite] = 2.0 / (high[finite] - low[finite])
    elif scaling != "none":
        raise ValueError(f"TrainConfig.proprio_scaling={scaling!r} is not one of bounds, none")
    pair = torch.as_tensor(np.stack((offset, scale)), dtype=torch.float32, device=device)
    return pair[0], pair[1]


def image_max_value(space: spaces.Box) -> float:
    """The divisor that maps the agent's uint8 pixels of ``space`` onto [0, 1].

    Integer spaces: their ``high`` (segmentation labels ``Box(0, 2)`` -> 2, RGB -> 255); float
    spaces: 255, because they are quantised onto 0..255 over their bounds first
    (:func:`agents.replay.uint8_bounds`).
    """
    if np.issubdtype(space.dtype, np.integer):
        return float(max(np.max(space.high), 1))
    return 255.0


def _check_spaces(
    obs_space: spaces.Dict, action_space: spaces.Box, config: TrainConfig
) -> tuple[int, int, int]:
    """Validate the env layout against the config; return image channels and proprio size.

    Images are ``(C, S, S)`` or ``(k, C, S, S)`` frame stacks (``k * C`` channels).
    """
    if not isinstance(obs_space, spaces.Dict):
        raise ValueError(f"observation space must be a gymnasium Dict, got {type(obs_space)}")
    fields = {"vision_key": config.vision_key, "tactile_key": config.tactile_key}
    fields["proprio_key"] = config.proprio_key
    missing = [f"{f}={k!r}" for f, k in fields.items() if k not in obs_space.spaces]
    if missing:
        raise ValueError(
            f"observation space lacks the keys TrainConfig.{', TrainConfig.'.join(missing)}; "
            f"the env's keys are {sorted(obs_space.spaces)} (set --vision-key, --tactile-key, "
            f"--proprio-key or TrainConfig fields to name them)"
        )
    channels = []
    for field in ("vision_key", "tactile_key"):
        key = fields[field]
        space = obs_space[key]
        shape: tuple[int, ...] = getattr(space, "shape", None) or ()
        if not isinstance(space, spaces.Box) or len(shape) not in (3, 4) or shape[-1] != shape[-2]:
            raise ValueError(
                f"observation {key!r} (TrainConfig.{field}) must be a Box of (C, H, H) images or "
                f"(k, C, H, H) frame stacks, got {space}"
            )
        if shape[-1] != config.image_size:
            raise ValueError(
                f"observation {key!r} is {shape[-2]}x{shape[-1]} but TrainConfig.image_size is "
                f"{config.image_size}; set image_size to the environment's image size"
            )
        channels.append(math.prod(shape[:-2]))
    if not isinstance(obs_space[config.proprio_key], spaces.Box):
        raise ValueError(
            f"observation {config.proprio_key!r} (TrainConfig.proprio_key) must be a Box, got "
            f"{obs_space[config.proprio_key]}"
        )
    if not isinstance(action_space, spaces.Box) or not (
        np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))
    ):
        raise ValueError(f"action space must be a bounded gymnasium Box, got {action_space}")
    proprio_dim = math.prod(obs_space[config.proprio_key].shape or ())
    return channels[0], channels[1], proprio_dim
