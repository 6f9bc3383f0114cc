"""Train an SB3 agent on a variant from a :class:`~training.recipe.Recipe`.

:func:`train` builds the native :class:`~formation_env.vector.FormationVecEnv`
(parameter sharing: one policy for every robot), wrapped in ``VecMonitor``
and, if asked, ``VecNormalize(norm_obs=False)`` (reward scaling only, so
the saved model needs no statistics to act), then:

1. residual mode: zeroes the policy's last layer so the learned action starts at 0
   (the env adds the paper's controller);
2. behaviour cloning: fits the policy to the baseline's actions (``bc_steps > 0``);
3. ``model.learn`` with checkpoints, the evaluation callback and a progress bar.

A run directory holds:

| file | content |
|---|---|
| ``config.yaml`` | the recipe used |
| ``tb/`` | TensorBoard logs (SB3's and ``eval/*``, ``baseline/*``) |
| ``checkpoints/model_<steps>_steps.zip`` (+ ``model_vecnormalize_<steps>_steps.json``) | checkpoints |
| ``best_model.zip``, ``final_model.zip`` (+ ``.json`` sidecars) | loadable by the benchmark: ``--policy run/final_model.zip`` |
| ``best.json`` | the metric of ``best_model.zip`` (and its sha256), so a resume keeps the best |
| ``final_vecnormalize.json`` | the reward-normalisation statistics at the end (``normalize_reward``) |
| ``evaluations.jsonl`` | one line per evaluation: steps, metrics, baseline's metrics |
"""

from __future__ import annotations

import json
import math
import sys
import time
import zipfile
from pathlib import Path

import numpy as np

from .build import make_vec_env, zero_mean_action
from .callbacks import FormationEvalCallback, NearStartsOff
from .persist import (
    apply_vecnormalize_state,
    checkpoint_problem,
    make_checkpoint_callback,
    newest_intact_checkpoint,
    save_model,
    save_model_atomic,
    save_vecnormalize,
    vecnormalize_path,
    write_versions,
)
from .recipe import Recipe, load_recipe, save_recipe


def make_env(recipe: Recipe, seed: int | None = None):
    """The training VecEnv of a recipe (:func:`training.build.make_vec_env`); ``critic: central``
    recipes get the state appended for the critic (:func:`training.mappo.make_env`)."""
    if recipe.critic == "central":
        from .mappo import make_env as central_env

        return central_env(recipe, seed)
    return make_vec_env(recipe, seed)


def _algo_class(recipe: Recipe):
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[recipe.algo]


def make_model(recipe: Recipe, env, tensorboard_log: str | None = None):
    """A fresh SB3 model for ``recipe`` on ``env`` (residual: learned part initialised at zero)."""
    import torch

    if recipe.critic == "central":
        from .mappo import make_model as central_model

        return central_model(recipe, env, tensorboard_log)

    kwargs = dict(recipe.algo_kwargs)
    policy_kwargs = recipe.sb3_policy_kwargs()
    if recipe.algo == "ppo":
        kwargs.setdefault("n_steps", 128)
        kwargs.setdefault("batch_size", 2048)
    model = _algo_class(recipe)(
        "MlpPolicy", env, learning_rate=recipe.learning_rate, gamma=recipe.gamma,
        seed=recipe.seed, device="cpu", verbose=0, tensorboard_log=tensorboard_log,
        policy_kwargs=policy_kwargs, **kwargs,
    )
    if recipe.init_from is not None:
        init_weights(model, recipe.init_from.replace("{seed}", str(recipe.seed)))
    elif recipe.residual:
        with torch.no_grad():
            zero_mean_action(model)
    return model


def init_weights(model, spec: str) -> None:
    """Load the network weights of ``spec`` (``zoo:<Variant>/<entry>/<seed>`` or a ``model.zip``) into
    ``model``'s policy, tensors only; ValueError naming what does not fit."""
    from formation_env.benchmark.sb3 import read_policy_weights

    if spec.startswith("zoo:"):
        from formation_env import zoo

        path = zoo.model_path(spec[4:])
    else:
        path = Path(spec).expanduser()
        if not path.is_file():
            raise ValueError(f"recipe init_from {spec!r}: no such model file.")
    state = read_policy_weights(path)
    own = model.policy.state_dict()
    wrong = sorted(k for k in set(own) | set(state) if k not in own or k not in state or own[k].shape != state[k].shape)
    if wrong:
        raise ValueError(f"recipe init_from {spec!r}: its network differs from the recipe's in {wrong[:4]} "
                         f"({len(wrong)} tensors); use the same net_arch, extractor and extractor_hidden.")
    model.policy.load_state_dict(state, strict=True)


# ------------------------------------------------------------ behaviour cloning
def collect_baseline(recipe: Recipe, n_decisions: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(obs (M, D), action (M, 2)) of the recipe's baseline controller acting in the training env.

    ``n_decisions`` steps of the batch, so M = n_decisions · n_envs · N rows.
    """
    from formation_env.vector import FormationVecEnv

    cfg = recipe.train_config()
    env = FormationVecEnv(cfg, recipe.n_envs, seed=seed)
    policy = recipe.baseline_policy(cfg)
    B, N = env.n_worlds, cfg.n_agents
    obs = env.reset()
    xs, ys = [], []
    for _ in range(n_decisions):
        act = policy.act_batch(obs.reshape(B, N, -1)).reshape(B * N, 2)
        xs.append(obs)
        ys.append(act)
        obs, _, _, _ = env.step(act)
    return np.concatenate(xs), np.concatenate(ys)


def behaviour_clone(model, obs: np.ndarray, actions: np.ndarray, epochs: int, lr: float,
                    batch_size: int, seed: int) -> list[float]:
    """Fit the policy's deterministic action to ``actions`` by MSE; returns the loss per epoch.

    PPO: the Gaussian's mean (before clipping); SAC: the actor's squashed action.
    """
    import torch

    pol = model.policy
    if hasattr(pol, "action_net"):
        params = (list(pol.features_extractor.parameters()) + list(pol.mlp_extractor.parameters())
                  + list(pol.action_net.parameters()))

        def mean_action(x):
            latent_pi = pol.mlp_extractor.forward_actor(pol.extract_features(x, pol.pi_features_extractor))
            return pol.action_net(latent_pi)
    else:
        params = list(pol.actor.parameters())

        def mean_action(x):
            return pol.actor(x, deterministic=True)

    opt = torch.optim.Adam(params, lr=lr)
    x_all = torch.as_tensor(obs, dtype=torch.float32)
    y_all = torch.as_tensor(actions, dtype=torch.float32)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    for _ in range(epochs):
        perm = torch.randperm(len(x_all), generator=gen)
        total = 0.0
        for i in range(0, len(perm), batch_size):
            idx = perm[i : i + batch_size]
            loss = torch.nn.functional.mse_loss(mean_action(x_all[idx]), y_all[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / len(perm))
    return losses


# ----------------------------------------------------------------- callbacks
def wall_time_before(out: Path, timesteps: int, ckpt: Path | None = None) -> float:
    """[s] the wall time a run had trained when it reached ``timesteps`` (its checkpoint ``ckpt``),
    so that a resumed run's evaluations and models count the wall time on from there, not from 0:
    what ``latest.json`` recorded with that checkpoint, else the time of the run's last evaluation
    at or before ``timesteps`` (``evaluations.jsonl``; short by the time since it), else 0."""
    if ckpt is not None:
        try:
            latest = json.loads((Path(ckpt).parent / "latest.json").read_text())
            if latest.get("model") == Path(ckpt).name and "wall_time_s" in latest:
                return float(latest["wall_time_s"])
        except (OSError, ValueError, AttributeError):
            pass
    prior = 0.0
    path = out / "evaluations.jsonl"
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue  # a line cut short by an interrupted write
            if isinstance(row, dict) and row.get("timesteps", math.inf) <= timesteps:
                prior = max(prior, float(row.get("wall_time_s", 0.0)))
    return prior


def _callbacks(recipe: Recipe, out: Path, resume: bool, wall_offset: float = 0.0):
    from stable_baselines3.common.callbacks import CallbackList

    cbs = []
    rows = recipe.n_envs * recipe.train_config().n_agents
    if recipe.near_starts is not None:
        cbs.append(NearStartsOff(recipe.near_starts["until"] * recipe.total_timesteps))
    if recipe.checkpoint_freq:
        cbs.append(make_checkpoint_callback(max(1, recipe.checkpoint_freq // rows), out / "checkpoints",
                                            wall_offset=wall_offset))
    if recipe.eval_freq:
        if recipe.critic == "central":
            from .mappo import ActorEvalCallback

            cbs.append(ActorEvalCallback(recipe, out, recipe.eval_freq, resume=resume, wall_offset=wall_offset))
        else:
            cbs.append(FormationEvalCallback(recipe, out, recipe.eval_freq, resume=resume, wall_offset=wall_offset))
    return CallbackList(cbs)


# Recipe keys a resume may change: how long, how fast, how often to save / evaluate.
RESUMABLE_KEYS = ("total_timesteps", "torch_threads", "checkpoint_freq", "eval_freq")


def check_same_run(recipe: Recipe, run_config: Path) -> None:
    """ValueError unless ``recipe`` is the run's recipe (``run_config``) up to :data:`RESUMABLE_KEYS`."""
    if not run_config.is_file():
        return
    try:
        old = load_recipe(run_config)
    except ValueError as exc:
        raise ValueError(f"--resume: cannot read the run's recipe {str(run_config)!r} ({exc}).") from exc
    a, b = old.to_dict(), recipe.to_dict()
    diff = [k for k in a if k not in RESUMABLE_KEYS and a[k] != b[k]]
    if diff:
        details = "; ".join(f"{k}: {a[k]!r} in the run, {b[k]!r} now" for k in diff)
        raise ValueError(f"--resume with a different recipe than the run's ({run_config}): {details}. "
                         f"Only {list(RESUMABLE_KEYS)} may change on a resume; start a new run (another --out) "
                         "for a different recipe.")


def _resume_checkpoint(recipe: Recipe, out: Path, resume, trust_pickle: bool) -> Path:
    needs = bool(recipe.normalize_reward)
    if resume == "last":
        ckpt, skipped = newest_intact_checkpoint(out, needs, trust_pickle)
        for p, why in skipped:
            print(f"formation-train: skipping damaged checkpoint {p.name}: {why}", file=sys.stderr)
        if ckpt is None:
            what = "no intact checkpoint" if skipped else "no checkpoint"
            raise ValueError(f"--resume last: {what} in {str(out / 'checkpoints')!r}; start the run without --resume.")
        if skipped:
            print(f"formation-train: resuming from {ckpt.name}, the newest intact checkpoint", file=sys.stderr)
        return ckpt
    ckpt = Path(resume)
    if not ckpt.is_file():
        raise ValueError(f"Checkpoint {str(ckpt)!r} does not exist; pass a checkpoints/model_<n>_steps.zip or 'last'.")
    problem = checkpoint_problem(ckpt, needs, trust_pickle)
    if problem:
        raise ValueError(f"Checkpoint {str(ckpt)!r} cannot be resumed from: {problem}; pick another one "
                         "(or --resume last for the newest intact one).")
    return ckpt


def train(recipe: Recipe, out_dir: str | Path, *, resume: str | Path | None = None,
          progress_bar: bool = True, trust_pickle: bool = False) -> Path:
    """Run ``recipe``, writing into ``out_dir``; returns the path of ``final_model.zip``.

    ``resume``: a checkpoint zip of this run (its VecNormalize statistics beside it are
    loaded too), or ``"last"`` for the run's newest intact checkpoint (what an
    interrupted run should do; damaged newer ones are skipped, with a message);
    training continues up to ``total_timesteps`` from its step count, and
    ``best_model.zip`` is only replaced by a better model than the persisted best.
    A resume must use the run's recipe (only :data:`RESUMABLE_KEYS` may change).

    Everything is checked (the resume, the model built from the recipe) before
    anything is written; then ``config.yaml`` and ``versions.json`` (the packages
    that made the run). A checkpoint is loaded without unpickling anything (weights
    through torch's ``weights_only`` loader, statistics from JSON) unless
    ``trust_pickle`` (SB3's full load; also needed for the ``.pkl`` statistics of older runs).
    """
    import torch

    torch.set_num_threads(recipe.torch_threads)
    t_start = time.time()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file, not a directory.")
    ckpt = None
    if resume is not None:
        ckpt = _resume_checkpoint(recipe, out, resume, trust_pickle)
        for cfg in dict.fromkeys((out / "config.yaml", ckpt.parent.parent / "config.yaml")):
            check_same_run(recipe, cfg)
    tb = str(out / "tb")
    prior = 0.0  # [s] the run's wall time before this resume
    env = make_env(recipe)
    try:
        if ckpt is not None:
            model = load_for_resume(recipe, ckpt, env, tb, trust_pickle)
        else:
            model = make_model(recipe, env, tensorboard_log=tb)
    except Exception:
        env.close()
        raise
    out.mkdir(parents=True, exist_ok=True)
    save_recipe(recipe, out / "config.yaml")
    write_versions(out)
    if ckpt is not None:
        remaining = max(0, recipe.total_timesteps - model.num_timesteps)
        prior = wall_time_before(out, model.num_timesteps, ckpt)
        t_start -= prior
    else:
        if recipe.bc_steps:
            t0 = time.time()
            x, y = collect_baseline(recipe, recipe.bc_steps, seed=recipe.seed + 1)
            losses = behaviour_clone(model, x, y, recipe.bc_epochs, recipe.bc_lr,
                                     recipe.bc_batch_size, recipe.seed)
            (out / "bc.json").write_text(json.dumps(
                {"rows": len(x), "epochs": recipe.bc_epochs, "mse_per_epoch": losses,
                 "seconds": time.time() - t0}, indent=2))
        remaining = recipe.total_timesteps
    if recipe.near_starts is not None and model.num_timesteps < recipe.near_starts["until"] * recipe.total_timesteps:
        env.set_attr("near_starts", (recipe.near_starts["noise"], recipe.near_starts["share"]))
    model.learn(remaining, callback=_callbacks(recipe, out, ckpt is not None, prior),
                progress_bar=progress_bar,
                reset_num_timesteps=ckpt is None, tb_log_name="run")
    if recipe.critic == "central":
        from .mappo import save_actor

        save_model_atomic(model, out / "final_mappo.zip")
        final = save_actor(model, out / "final_model.zip", recipe.train_config(), recipe,
                           time.time() - t_start)
    else:
        final = save_model(model, out / "final_model.zip", recipe, time.time() - t_start)
    if recipe.normalize_reward:
        save_vecnormalize(model.get_vec_normalize_env(), out / "final_vecnormalize.json")
    env.close()
    return final


def load_for_resume(recipe: Recipe, ckpt: Path, env, tb: str, trust_pickle: bool = False):
    """The model of checkpoint ``ckpt`` on ``env`` (whose VecNormalize gets the saved statistics).

    Safe by default: a fresh model of ``recipe`` gets the checkpoint's weights and
    optimizer states (``*.pth``, read with ``weights_only=True``) and its step count
    (plain JSON); the pickled entries of the zip's ``data`` are never read.
    """
    from stable_baselines3.common.save_util import load_from_zip_file, recursive_setattr

    if recipe.normalize_reward:
        from stable_baselines3.common.vec_env import unwrap_vec_normalize

        stats = vecnormalize_path(ckpt)
        if stats.is_file():
            apply_vecnormalize_state(unwrap_vec_normalize(env), json.loads(stats.read_text()))
        elif trust_pickle:
            from stable_baselines3.common.vec_env import VecNormalize

            env = VecNormalize.load(str(vecnormalize_path(ckpt, ".pkl")), env.venv)
    if trust_pickle:
        return _algo_class(recipe).load(str(ckpt), env=env, device="cpu", tensorboard_log=tb)
    model = make_model(recipe, env, tensorboard_log=tb)
    _, params, variables = load_from_zip_file(str(ckpt), load_data=False, device="cpu")
    try:
        model.set_parameters(params, exact_match=True, device="cpu")
        for name in model._get_torch_save_params()[1]:
            recursive_setattr(model, f"{name}.data", variables[name].data)
    except (ValueError, RuntimeError, KeyError, TypeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"Checkpoint {str(ckpt)!r} does not fit the recipe's network ({first}).") from None
    with zipfile.ZipFile(ckpt) as zf:
        data = json.loads(zf.read("data"))
    for key in ("num_timesteps", "_episode_num", "_n_updates"):
        if isinstance(data.get(key), int):
            setattr(model, key, data[key])
    return model
