"""``python -m train --algo finetune --init DETECTOR --out DIR``: PPO fine-tuning of a learned detector.

The policy *is* the detector (``train.detector.build_network``, weights loaded from the
``--init`` folder's ``detector.npz``), reading the env's observation: the env is built with
``window_frames`` = the detector's window and a decision every 10 frames, the observation (scaled
frames) is scaled back to physical frames and turned into the detector's input channels by
:func:`torch_input_channels`, the torch twin of ``monitors.learned.input_channels`` (same scales,
same clip). The action probabilities are the lane-mirror average of the network's probabilities
on the window and on its mirror, exactly as ``monitors.learned.probabilities`` computes them, so
the initial stochastic policy's P(keep), P(lane 1), P(lane 2) are the detector's, and the policy is
lane-equivariant at every update. The policy is latched like the monitor: once a lane is
passivated (the observation's mode flags) and on the reset observation (the first frame repeated,
on which the monitor does not act) it keeps with probability 1, and those steps carry no gradient.

The value head is new: a small MLP on the detector's hidden layer (the sum over the window and its
mirror: lane-invariant), *detached*, so the critic's loss never moves the detector; it is trained
alone for ``value_warmup`` rollouts before the policy moves.

Reward: the env's terms (``hydro_env.config.RewardConfig``; damage in units of the budget, false
passivation, budget spent, surface lost) with the weights given. Against forgetting isolation:
a small learning rate and clip range, PPO's ``target_kl`` early stop, and after every PPO update
an auxiliary supervised phase: cross-entropy of the policy's probabilities against the
simulator's truth at the steps just collected (0 keep, the failed lane once an action there would
count as a detection, as ``train.detector.step_labels``), weight ``aux_coef``.

Afterwards the network is exported back to the detector's numpy format (the same ``detector.npz``
keys), the decision rule re-tuned on dev + stress_dev keep-flights only
(``train.detector.tune_rule``), and the folder written with its card, ``curve.json`` (per rollout)
and ``rule_table.json``.
"""
from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from hydro_env.checks import integer, number
from hydro_env.config import RewardConfig
from hydro_env.env_core import FEATURE_SCALE, FEATURES
from monitors.base import MODE
from monitors.learned import CLIP, DEFAULT_CHANNEL_SET, MIRROR, MIRROR_SIGN, arch_channels, channel_list, load_nets

from . import detector as D
from .model_io import versions

# what the card records of each checkpoint's chosen rule on the tuning flights
CHECKPOINT_KEYS = ("damaging_detected", "omf_detected", "false_passivations", "early_passivations", "wrong_lane",
                   "latency_periods_median")


# ------------------------------------------------------------------ the detector as a torch module
def load_detector(path: str, what: str = "--init") -> tuple[dict, dict, dict]:
    """(weights, architecture, card) of a one-network detector folder; ValueError naming ``what``
    otherwise (an ensemble is refused: fine-tune one of its members)."""
    nets, card = load_nets(path, what)
    if nets.is_ensemble:
        raise ValueError(f"{what} {path!r} is an ensemble of {len(nets.members)} networks; fine-tuning takes one "
                         f"network: give one of its members (their folders are in the card's 'members')")
    w, arch = nets.members[0]
    channel_set = arch_channels(arch)[0]
    if channel_set != DEFAULT_CHANNEL_SET:
        raise ValueError(f"{what} {path!r} takes the {channel_set!r} channel set; fine-tuning's torch "
                         f"inputs (torch_input_channels) make the {DEFAULT_CHANNEL_SET!r} set only")
    if not arch.get("symmetrize", True):
        raise ValueError(f"{what} {path!r}: the detector is not lane-mirror symmetrised; fine-tuning keeps the "
                         f"policy lane-equivariant and needs symmetrize = true")
    return dict(w.arrays), arch, card


def torch_input_channels(obs, window_frames: int):
    """(B, N_CHANNELS, window_frames) float32 network inputs from (B, window_frames * 9) env
    observations: ``monitors.learned.input_channels`` of the physical frames (FEATURE_SCALE undone)."""
    import torch
    b = obs.shape[0]
    scale = torch.as_tensor(FEATURE_SCALE, dtype=torch.float64)
    w = (obs.to(torch.float64).reshape(b, window_frames, len(FEATURES)) * scale).to(torch.float32)
    ch = channel_list(w, lambda x: x - x.mean(dim=-1, keepdim=True))
    return torch.clamp(torch.stack(ch, dim=-2), -CLIP, CLIP)


def _modules():
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    class DetectorExtractor(nn.Module):
        """The ``mlp_extractor``: latent_pi the (masked) log-probabilities of the symmetrised detector,
        latent_vf a value latent on the detector's detached, lane-invariant hidden layer."""

        def __init__(self, arch: dict, value_hidden: int = 64, temperature: float = 1.0):
            super().__init__()
            self.window = int(arch["window_frames"])
            self.net, _ = D.build_network(self.window, tuple(arch["channels"]), tuple(arch["strides"]),
                                          int(arch["kernel"]), int(arch["hidden"]))
            self.register_buffer("mirror", torch.as_tensor(MIRROR, dtype=torch.long), persistent=False)
            self.register_buffer("mirror_sign", torch.as_tensor(MIRROR_SIGN)[:, None], persistent=False)
            self.register_buffer("swap", torch.tensor([0, 2, 1]), persistent=False)
            self.register_buffer("keep_only", torch.tensor([0.0, -1e4, -1e4]), persistent=False)
            self.value = nn.Sequential(nn.Linear(int(arch["hidden"]) + 1, value_hidden), nn.Tanh())
            self.latent_dim_pi, self.latent_dim_vf = 3, value_hidden
            self.temperature = float(temperature)

        def detector(self, obs):
            """(log-probabilities (B, 3) of the symmetrised detector, lane-invariant hidden (B, H))."""
            x = torch_input_channels(obs, self.window)
            xm = x[:, self.mirror, :] * self.mirror_sign
            b = x.shape[0]
            h = self.net.features(torch.cat([x, xm]))
            lp = torch.log_softmax(self.net.out(h), dim=1)
            lp = torch.logaddexp(lp[:b], lp[b:][:, self.swap]) - math.log(2.0)
            return lp, h[:b] + h[b:]

        def latched(self, obs):
            """(B,) the steps on which the monitor does not decide: a lane already passivated, or the
            reset observation (every frame equal)."""
            fr = obs.reshape(obs.shape[0], self.window, len(FEATURES))
            passivated = (fr[:, -1, list(MODE)] > 0.5).any(dim=1)
            return passivated | (fr == fr[:, :1]).all(dim=2).all(dim=1)

        def _both(self, obs):
            lp, h = self.detector(obs)
            done = self.latched(obs)
            # the rollout policy is softmax(log p / temperature): below 1 it samples a passivation the
            # detector gives little probability far less often, closer to the deployed threshold rule
            pi = torch.where(done[:, None], self.keep_only.expand_as(lp), lp / self.temperature)
            vf = self.value(torch.cat([h.detach(), done[:, None].to(h.dtype)], dim=1))
            return pi, vf

        def forward(self, obs):
            return self._both(obs)

        def forward_actor(self, obs):
            return self._both(obs)[0]

        def forward_critic(self, obs):
            return self._both(obs)[1]

    class DetectorPolicy(ActorCriticPolicy):
        """PPO policy whose features-to-logits path is the detector (policy_kwargs ``arch``: the
        detector's architecture; ``value_hidden``)."""

        def __init__(self, observation_space, action_space, lr_schedule, arch: dict | None = None,
                     value_hidden: int = 64, temperature: float = 1.0, **kwargs):
            self.arch, self.value_hidden, self.temperature = dict(arch), int(value_hidden), float(temperature)
            kwargs.setdefault("ortho_init", False)  # the detector's weights are loaded, not initialised
            super().__init__(observation_space, action_space, lr_schedule, **kwargs)

        def _build_mlp_extractor(self) -> None:
            self.mlp_extractor = DetectorExtractor(self.arch, self.value_hidden, self.temperature)

        def _build(self, lr_schedule) -> None:
            super()._build(lr_schedule)
            self.action_net = nn.Identity()  # latent_pi already is the log-probabilities
            self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

        def _get_constructor_parameters(self) -> dict:
            data = super()._get_constructor_parameters()
            data.update(arch=self.arch, value_hidden=self.value_hidden, temperature=self.temperature)
            return data

        @property
        def detector_net(self):
            return self.mlp_extractor.net

        def load_detector(self, weights: dict) -> None:
            """Copy ``detector.npz`` arrays into the network (shapes checked)."""
            net = self.detector_net
            target = {f"conv{j}.{p}": getattr(c, p) for j, c in enumerate(net.convs) for p in ("weight", "bias")}
            target.update({f"{n}.{p}": getattr(getattr(net, n), p) for n in ("hidden", "out") for p in ("weight", "bias")})
            if set(target) != set(weights):
                raise ValueError(f"--init: detector.npz holds {sorted(weights)}, the architecture needs {sorted(target)}")
            with torch.no_grad():
                for k, t in target.items():
                    a = np.asarray(weights[k])
                    if tuple(a.shape) != tuple(t.shape):
                        raise ValueError(f"--init: detector.npz {k} has shape {a.shape}, the architecture needs "
                                         f"{tuple(t.shape)}")
                    t.copy_(torch.from_numpy(a.astype(np.float32)))

        def export(self) -> dict:
            """The network in ``detector.npz`` form (``monitors.learned.CNNWeights``)."""
            return self.detector_net.export()

        def detector_probabilities(self, obs: np.ndarray) -> np.ndarray:
            """(B, 3) the symmetrised detector's probabilities on env observations (no latch)."""
            with torch.no_grad():
                return self.mlp_extractor.detector(torch.as_tensor(obs, dtype=torch.float32))[0].exp().numpy()

    return DetectorExtractor, DetectorPolicy


# ------------------------------------------------------------------ PPO with the auxiliary phase
def _ppo_class():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    class FinetunePPO(PPO):
        """PPO, then a supervised phase on the rollout's truth labels (``aux_labels``, filled by
        :class:`StepLabels`); the policy held still for the first ``value_warmup`` rollouts."""

        def __init__(self, *args, aux_coef: float = 1.0, aux_epochs: int = 1, value_warmup: int = 2, **kwargs):
            super().__init__(*args, **kwargs)
            self.aux_coef, self.aux_epochs, self.value_warmup = float(aux_coef), int(aux_epochs), int(value_warmup)
            self.aux_labels = None
            self.rollouts = 0
            self.last_aux_loss = None
            params = list(self.policy.detector_net.parameters())
            self.aux_optimizer = torch.optim.Adam(params, lr=self.lr_schedule(1), eps=1e-5)

        def train(self) -> None:
            self.rollouts += 1
            frozen = self.rollouts <= self.value_warmup
            for p in self.policy.detector_net.parameters():
                p.requires_grad_(not frozen)
            super().train()
            for p in self.policy.detector_net.parameters():
                p.requires_grad_(True)
            if not frozen and self.aux_coef > 0 and self.aux_labels is not None:
                self.last_aux_loss = self._aux_phase()

        def _aux_phase(self) -> float:
            buf = self.rollout_buffer
            obs = buf.observations.reshape(-1, buf.observations.shape[-1])
            # PPO's pass over the buffer flattened it env-major (RolloutBuffer.swap_and_flatten)
            y = (self.aux_labels.swapaxes(0, 1) if buf.generator_ready else self.aux_labels).reshape(-1)
            idx = np.flatnonzero(y >= 0)
            losses = []
            ext = self.policy.mlp_extractor
            for _ in range(self.aux_epochs):
                perm = idx[torch.randperm(idx.size).numpy()]
                for b0 in range(0, perm.size, self.batch_size):
                    sel = perm[b0:b0 + self.batch_size]
                    lp, _h = ext.detector(torch.as_tensor(obs[sel]))
                    loss = self.aux_coef * torch.nn.functional.nll_loss(lp, torch.as_tensor(y[sel]))
                    self.aux_optimizer.zero_grad()
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(self.policy.detector_net.parameters(), self.max_grad_norm)
                    self.aux_optimizer.step()
                    losses.append(loss.item())
            out = float(np.mean(losses)) if losses else float("nan")
            self.logger.record("train/aux_loss", out)
            return out

    class StepLabels(BaseCallback):
        """Per rollout step and env: the truth label of the observation the action was chosen on (0 keep,
        the failed lane from onset + 1 frame, -1 latched: passivated or a reset observation), plus the
        learning curve (per rollout: flights ended, their outcomes under the stochastic policy, and the
        supervised phase's loss of the update before the rollout) and the wall-clock stop."""

        def __init__(self, deadline: float, log=print, checkpoint_every: int = 0):
            super().__init__()
            self.deadline, self.log = deadline, log
            self.curve, self.t0 = [], time.perf_counter()
            # (steps, exported weights) every ``checkpoint_every`` environment steps (0: none)
            self.checkpoint_every, self.checkpoints = int(checkpoint_every), []

        def _on_training_start(self) -> None:
            self.current = np.full(self.model.n_envs, -1, np.int64)  # the first observation is a reset one
            self.ret = np.zeros(self.model.n_envs)
            self._new_stats()

        def _new_stats(self):
            self.stats = {"flights": 0, "healthy": 0, "false": 0, "omf": 0, "right_lane": 0, "wrong_lane": 0,
                          "damaging": 0, "spent": 0, "return_sum": 0.0}

        def _on_rollout_start(self) -> None:
            self.model.aux_labels = np.full((self.model.n_steps, self.model.n_envs), -1, np.int64)

        def _on_step(self) -> bool:
            self.model.aux_labels[self.model.rollout_buffer.pos] = self.current
            infos, dones = self.locals["infos"], np.asarray(self.locals["dones"], bool)
            col = {k: np.array([inf[k] for inf in infos]) for k in
                   ("time_s", "omf_onset_s", "omf_lane", "passivated_1", "passivated_2", "budget_used", "damaging")}
            lab = D.truth_label(col["time_s"], col["omf_onset_s"], col["omf_lane"])
            lab[col["passivated_1"] | col["passivated_2"] | dones] = -1
            self.current = lab
            self.ret += np.asarray(self.locals["rewards"], np.float64)
            s = self.stats
            for i in np.flatnonzero(dones):
                lane, p = int(col["omf_lane"][i]), (bool(col["passivated_1"][i]), bool(col["passivated_2"][i]))
                s["flights"] += 1
                s["return_sum"] += float(self.ret[i])
                self.ret[i] = 0.0
                s["spent"] += int(col["budget_used"][i] >= 1.0)
                if lane == 0:
                    s["healthy"] += 1
                    s["false"] += int(p[0] or p[1])
                else:
                    s["omf"] += 1
                    s["damaging"] += int(col["damaging"][i] == 1)
                    s["right_lane"] += int(p[lane - 1] and not p[2 - lane])
                    s["wrong_lane"] += int(p[2 - lane])
            return time.perf_counter() < self.deadline

        def _on_rollout_end(self) -> None:
            s = self.stats
            row = {"steps": int(self.model.num_timesteps), "wall_s": round(time.perf_counter() - self.t0, 1),
                   "flights": s["flights"],
                   "mean_return": round(s["return_sum"] / s["flights"], 4) if s["flights"] else None,
                   "false_rate": round(s["false"] / s["healthy"], 4) if s["healthy"] else None,
                   "right_lane_rate": round(s["right_lane"] / s["omf"], 4) if s["omf"] else None,
                   "wrong_lane_rate": round(s["wrong_lane"] / s["omf"], 4) if s["omf"] else None,
                   "spent_rate": round(s["spent"] / s["flights"], 4) if s["flights"] else None,
                   "aux_loss": None if self.model.last_aux_loss is None else round(self.model.last_aux_loss, 5)}
            self.curve.append(row)
            self.log("  " + "  ".join(f"{k} {v}" for k, v in row.items()))
            self._new_stats()
            n = self.checkpoint_every
            if n and self.model.num_timesteps >= n * (len(self.checkpoints) + 1):
                self.checkpoints.append((int(self.model.num_timesteps), self.model.policy.export()))

    return FinetunePPO, StepLabels


# ------------------------------------------------------------------ the command
PPO_DEFAULTS = {"learning_rate": 1e-5, "clip_range": 0.1, "n_steps": 128, "batch_size": 512, "n_epochs": 4,
                "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.0, "vf_coef": 0.5, "max_grad_norm": 0.5,
                "target_kl": 0.02}


def _check(name, v, lo, hi, kind=float):
    """hydro_env.checks' integer or number check of a command-line value."""
    return integer(name, v, lo, hi) if kind is int else number(name, v, lo, hi)


FINETUNE_SCENARIOS = ("default", *D.TRAINING_MIXTURES)


def scenario_distribution(name: str):
    """The scenarios fine-tuning flies: ``default`` the default generator (the dev/test
    distribution), or a training mixture of ``train.detector.training_mixture`` as one
    :class:`hydro_env.scenarios.ScenarioMixture`, each family weighted by its flights there."""
    from hydro_env.scenarios import ScenarioGenerator, ScenarioMixture
    if name not in FINETUNE_SCENARIOS:
        raise ValueError(f"--scenarios must be one of {list(FINETUNE_SCENARIOS)}, got {name!r}")
    if name == "default":
        return ScenarioGenerator()
    mix = D.training_mixture(1.0, name)
    return ScenarioMixture(tuple(g for _f, g, _n in mix), tuple(float(n) for _f, _g, n in mix),
                           tuple(f for f, _g, _n in mix))


def build_model(init: str, n_envs: int = 16, seed: int = 0, reward: RewardConfig | None = None,
                ppo: dict | None = None, aux_coef: float = 1.0, value_warmup: int = 2, env_threads: int | None = None,
                scenarios: str = "default", temperature: float = 1.0):
    """(model, weights, arch, card): the PPO model whose policy is the ``init`` detector, on the
    batched env with the detector's window, flying ``scenarios`` (:func:`scenario_distribution`)."""
    import torch
    from hydro_env.sb3 import SB3VecEnv
    weights, arch, card = load_detector(init)
    _e, DetectorPolicy = _modules()
    FinetunePPO, _cb = _ppo_class()
    torch.manual_seed(seed)
    if env_threads is not None:
        import numba
        numba.set_num_threads(env_threads)
    venv = SB3VecEnv(num_envs=n_envs, seed=seed, window_frames=int(arch["window_frames"]),
                     decision_frames=D.DECISION_FRAMES, reward=reward or RewardConfig(),
                     scenario_generator=scenario_distribution(scenarios))
    kw = {**PPO_DEFAULTS, **(ppo or {})}
    model = FinetunePPO(DetectorPolicy, venv, seed=seed, device="cpu", verbose=0,
                        policy_kwargs={"arch": arch, "temperature": temperature}, aux_coef=aux_coef,
                        value_warmup=value_warmup, **kw)
    model.policy.load_detector(weights)
    return model, weights, arch, card


def run(init: str, out: str, total_steps: int = 10_000_000, minutes: float = 20.0, n_envs: int = 16, seed: int = 0,
        data: str | None = None, reward: dict | None = None, ppo: dict | None = None, aux_coef: float = 1.0,
        value_warmup: int = 2, tune_scale: float = 1.0, torch_threads: int = 1, command: list[str] | None = None,
        checkpoint_every: int = 0, scenarios: str = "default", temperature: float = 1.0,
        tuning_suites=("dev", "stress_dev"), log=print) -> str:
    """Fine-tune ``init`` with PPO, export, re-tune the rule on ``tuning_suites``, write ``out``.

    With ``checkpoint_every`` > 0 the network is also kept every that many environment steps; each
    kept network and the last one get their own rule on the tuning suites, and the folder holds the
    best of them by :func:`train.detector.select_checkpoint` (the tuning flights only)."""
    # every argument checked before any work
    load_detector(init)
    total_steps = _check("--total-steps", total_steps, 1, 10**9, int)
    minutes = _check("--minutes", minutes, 1e-3, 600)
    n_envs = _check("--n-envs", n_envs, 1, 1024, int)
    seed = _check("--seed", seed, 0, 2**31 - 1, int)
    aux_coef = _check("--aux-coef", aux_coef, 0.0, 100.0)
    value_warmup = _check("--value-warmup", value_warmup, 0, 1000, int)
    tune_scale = _check("tune_scale", tune_scale, 1e-3, 1.0)
    torch_threads = _check("--torch-threads", torch_threads, 1, 64, int)
    checkpoint_every = _check("--checkpoint-every", checkpoint_every, 0, 10**9, int)
    scenario_distribution(scenarios)
    temperature = _check("--temperature", temperature, 0.05, 5.0)
    from .supervised import check_detector_outputs, check_tuning_suites, tune_and_report, tuning_flights
    tuning_suites = check_tuning_suites(tuning_suites)
    ppo = {**PPO_DEFAULTS, **(ppo or {})}
    unknown = sorted(set(ppo) - set(PPO_DEFAULTS))
    if unknown:
        raise ValueError(f"unknown PPO setting(s) {unknown}; allowed: {list(PPO_DEFAULTS)}")
    ppo["learning_rate"] = _check("--learning-rate", ppo["learning_rate"], 1e-9, 1e-2)
    ppo["clip_range"] = _check("--clip-range", ppo["clip_range"], 1e-4, 1.0)
    ppo["n_steps"] = _check("--n-steps", ppo["n_steps"], 2, 100_000, int)
    ppo["batch_size"] = _check("--batch-size", ppo["batch_size"], 2, 10**6, int)
    ppo["n_epochs"] = _check("--n-epochs", ppo["n_epochs"], 1, 100, int)
    ppo["gamma"] = _check("--gamma", ppo["gamma"], 0.0, 1.0)
    if ppo["target_kl"] is not None:
        ppo["target_kl"] = _check("--target-kl", ppo["target_kl"], 1e-6, 10.0)
    try:
        reward_cfg = RewardConfig(**(reward or {}))
    except TypeError as exc:
        raise ValueError(f"reward: {exc}; allowed: {list(RewardConfig.__dataclass_fields__)}") from exc
    check_detector_outputs(out, data)
    import torch
    torch.set_num_threads(torch_threads)
    os.makedirs(out, exist_ok=True)
    t_start = time.perf_counter()

    log(f"[1/3] PPO from {init}: n_envs {n_envs}, up to {total_steps} steps or {minutes:g} min")
    model, w0, arch, card0 = build_model(init, n_envs, seed, reward_cfg, ppo, aux_coef, value_warmup,
                                         scenarios=scenarios, temperature=temperature)
    _F, StepLabels = _ppo_class()
    cb = StepLabels(time.perf_counter() + 60.0 * minutes, log, checkpoint_every)
    t_learn = time.perf_counter()
    model.learn(total_timesteps=total_steps, callback=cb)
    learn_s = time.perf_counter() - t_learn
    steps = int(model.num_timesteps)
    weights = model.policy.export()
    model.get_env().close()
    log(f"  {steps} steps in {learn_s:.0f} s ({steps / max(learn_s, 1e-9):.0f} steps/s), "
        f"{model.rollouts} updates")

    log(f"[2/3] decision rule on {' + '.join(tuning_suites)} keep-flights")
    tune_fl = tuning_flights(data, tune_scale, log, tuning_suites)
    candidates = [(s, w) for s, w in cb.checkpoints if s < steps] + [(steps, weights)]
    tuned = []
    for k, (s_k, w_k) in enumerate(candidates):
        if len(candidates) > 1:
            log(f"  checkpoint {k + 1}/{len(candidates)} at {s_k} steps")
        tuned.append((s_k, w_k, *tune_and_report(w_k, arch, tune_fl, log)))
    best = D.select_checkpoint([t[4] for t in tuned])
    kept_steps, weights, rule, table, chosen = tuned[best]
    checkpoint_rows = [{"steps": t[0], "threshold": t[2].threshold, "persistence": t[2].persistence,
                        **{k: t[4][k] for k in CHECKPOINT_KEYS}} for t in tuned]
    if len(candidates) > 1:
        log(f"  kept the network at {kept_steps} steps (checkpoint {best + 1} of {len(candidates)})")
    card = {
        "name": os.path.basename(os.path.normpath(out)), "algo": "finetune", "teacher": None, "seed": seed,
        "init": {"path": os.path.abspath(init), "name": card0.get("name"), "algo": card0.get("algo"),
                 "decision_rule": card0.get("decision_rule")},
        "data": {"tuning_suites": list(tuning_suites), "tuning_scale": tune_scale, "tuning_flights": len(tune_fl)},
        "training": {"ppo": ppo, "n_envs": n_envs, "reward": vars(reward_cfg), "aux_coef": aux_coef,
                     "value_warmup": value_warmup, "temperature": temperature,
                     "total_steps_asked": total_steps, "minutes": minutes,
                     "steps": steps, "updates": model.rollouts, "steps_per_s": round(steps / max(learn_s, 1e-9), 1),
                     "checkpoint_every": checkpoint_every, "kept_steps": kept_steps, "checkpoints": checkpoint_rows,
                     "env": {"window_frames": int(arch["window_frames"]), "decision_frames": D.DECISION_FRAMES,
                             "scenarios": scenarios}},
        "wall_time_s": {"training": round(learn_s, 1), "total": round(time.perf_counter() - t_start, 1)},
        "rule_on_tuning_suites": chosen, "command": command or [], "versions": versions(),
    }
    log("[3/3] writing")
    D.write_detector(out, weights, arch, rule, card, {"curve.json": cb.curve, "rule_table.json": table})
    log(f"wrote {out}/ in {time.perf_counter() - t_start:.0f} s")
    return out


def main(argv: list[str]) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m train --algo finetune", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", required=True, choices=("finetune",))
    ap.add_argument("--init", required=True, metavar="DETECTOR", help="the detector folder to start from")
    ap.add_argument("--out", required=True, metavar="DIR", help="the detector folder to write")
    ap.add_argument("--total-steps", type=int, default=10_000_000, help="environment steps (all envs together)")
    ap.add_argument("--minutes", type=float, default=20.0, help="wall-clock budget of the PPO phase (default 20)")
    ap.add_argument("--n-envs", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", metavar="DIR", help="cache of the dev / stress_dev keep-flights (.npz)")
    ap.add_argument("--aux-coef", type=float, default=1.0, help="weight of the supervised phase (0: none)")
    ap.add_argument("--value-warmup", type=int, default=2, help="rollouts that train only the value head")
    ap.add_argument("--torch-threads", type=int, default=1)
    ap.add_argument("--tuning-suites", default="dev,stress_dev",
                    help="comma-separated suites the rule (and a checkpoint) is chosen on: dev, stress_dev, wide_dev")
    ap.add_argument("--temperature", type=float, default=1.0,
                    help="rollout policy softmax(log p / T); below 1 samples unlikely passivations less (default 1)")
    ap.add_argument("--scenarios", default="default", choices=FINETUNE_SCENARIOS,
                    help="what the PPO env flies: default (the default generator) or a training mixture "
                         "(standard, wide: the families of python -m train --algo supervised --mixture)")
    ap.add_argument("--checkpoint-every", type=int, default=0, metavar="STEPS",
                    help="also keep the network every STEPS env steps and write the best one on the tuning "
                         "suites (default 0: the last one)")
    for k, v in PPO_DEFAULTS.items():
        if k in ("gae_lambda", "ent_coef", "vf_coef", "max_grad_norm"):
            continue
        ap.add_argument("--" + k.replace("_", "-"), type=type(v), default=v)
    for k, f in RewardConfig.__dataclass_fields__.items():
        ap.add_argument("--" + k.replace("_", "-"), type=float, default=f.default, help="reward weight")
    a = ap.parse_args(argv)
    ppo = {k: getattr(a, k) for k in PPO_DEFAULTS if hasattr(a, k)}
    reward = {k: getattr(a, k) for k in RewardConfig.__dataclass_fields__}
    try:
        run(a.init, a.out, a.total_steps, a.minutes, a.n_envs, a.seed, a.data, reward, ppo, a.aux_coef,
            a.value_warmup, torch_threads=a.torch_threads, command=["python", "-m", "train", *argv],
            checkpoint_every=a.checkpoint_every, scenarios=a.scenarios, temperature=a.temperature,
            tuning_suites=a.tuning_suites)
    except ValueError as exc:
        print(f"python -m train: error: {exc}", file=sys.stderr)
        return 2
    return 0
