"""A BenchMARL actor exported to weights + JSON: round trip, BenchMARL's exact actions, the benchmark spec, errors."""

import json
import pickle

import numpy as np
import pytest

from formation_env import make_config
from formation_env.benchmark import policies as pol
from formation_env.integrations import benchmarl_actor as fmt

from .conftest import cli

pytest.importorskip("benchmarl")
torch = pytest.importorskip("torch")

SETTINGS = {"substeps": 10, "max_cycles": 30}


def trained(tmp_path_factory, algorithm: str, share_params: bool):
    """A BenchMARL experiment after one tiny update, and the folder its actor was exported to."""
    from formation_env.integrations.benchmarl import build, export_actor

    root = tmp_path_factory.mktemp(f"{algorithm}_{share_params}")
    exp, info = build(algorithm, "OrientedAggregation", frames=60, seed=3, max_cycles=SETTINGS["max_cycles"],
                      n_envs=2, frames_per_batch=60, minibatch=60, minibatch_iters=1,
                      overrides={"substeps": 10}, num_cells=(16, 8), share_params=share_params,
                      out=str(root))
    exp.run()
    assert info["overrides"] == SETTINGS
    return exp, export_actor(exp, root / "actor", info["overrides"], training={"frames": 60}), info


@pytest.fixture(scope="module", params=[("mappo", True), ("ippo", False)], ids=["mappo-shared", "ippo-per-robot"])
def run(request, tmp_path_factory):
    return trained(tmp_path_factory, *request.param)


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    return trained(tmp_path_factory, "mappo", True)


def benchmarl_actions(exp, td):
    """BenchMARL's own deterministic actions (how its evaluation acts) for the observations of ``td``."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        return exp.policy(td.select(("robot", "observation")).clone())["robot", "action"].numpy()


def rollout(exp, steps=40, seed=5):
    env = exp.task.get_env_fun(num_envs=1, continuous_actions=True, seed=seed, device="cpu")()
    td = env.rollout(steps, break_when_any_done=False)
    return td[0] if env.batch_size else td  # the batched env: its one world


def test_export_holds_weights_only_and_every_setting(run):
    exp, folder, info = run
    meta = json.loads((folder / fmt.META).read_text())
    assert meta["settings"] == {"variant": "OrientedAggregation", "overrides": SETTINGS,
                                "train_overrides": SETTINGS, "selected_on": None}
    share = exp.config.share_policy_params
    assert meta["network"] == {"sizes": [42, 16, 8, 4], "activation": "tanh", "share_params": share, "n_agents": 6}
    assert meta["actions"] == {"distribution": "TanhNormal", "low": [-1.0, -1.0], "high": [1.0, 1.0]}
    state = torch.load(folder / fmt.WEIGHTS, weights_only=True)
    lead = () if share else (6,)
    assert {k: tuple(v.shape) for k, v in state.items()} == {
        "weight_0": (*lead, 16, 42), "bias_0": (*lead, 16), "weight_1": (*lead, 8, 16), "bias_1": (*lead, 8),
        "weight_2": (*lead, 4, 8), "bias_2": (*lead, 4)}
    # the exported tensors are the actor's trained weights, not its initial ones
    mlp = [m for m in exp.algorithm.get_policy_for_loss("robot").modules() if type(m).__name__ == "Mlp"][0]
    assert torch.equal(state["weight_1"], mlp.mlp.params["2", "weight"].detach())


def test_loaded_actor_acts_exactly_as_benchmarls_deterministic_policy(run):
    exp, folder, _ = run
    td = rollout(exp)
    obs = td["robot", "observation"].numpy()  # (40, 6, 42)
    policy = pol.load_policy(f"benchmarl:{folder}", make_config("OrientedAggregation", **SETTINGS))
    ours = policy.act_batch(obs)
    ref = benchmarl_actions(exp, td)
    assert ours.shape == (40, 6, 2) and ours.dtype == np.float32
    np.testing.assert_array_equal(ours, ref)
    assert np.unique(ours).size > 100  # real, varied actions, not a constant


def test_saturated_actions_match_too(tmp_path_factory):
    """Large last-layer weights push tanh to its clamp at ±(1 − 1e-6): ours clamps the same."""
    from formation_env.integrations.benchmarl import export_actor

    exp, _, info = trained(tmp_path_factory, "mappo", True)
    mlp = [m for m in exp.algorithm.get_policy_for_loss("robot").modules() if type(m).__name__ == "Mlp"][0]
    with torch.no_grad():
        mlp.mlp.params["4", "weight"].mul_(1e4)
    folder = export_actor(exp, tmp_path_factory.mktemp("sat") / "actor", info["overrides"])
    td = rollout(exp, steps=10)
    ours = pol.load_policy(f"benchmarl:{folder}", make_config("OrientedAggregation", **SETTINGS)).act_batch(
        td["robot", "observation"].numpy())
    ref = benchmarl_actions(exp, td)
    np.testing.assert_array_equal(ours, ref)
    assert np.abs(ours).max() == np.float32(1 - 1e-6) and (np.abs(ours) == np.float32(1 - 1e-6)).mean() > 0.5


def test_the_spec_records_its_settings_and_the_benchmark_scores_it_at_them(shared, tmp_path):
    _, folder, _ = shared
    spec = f"benchmarl:{folder}"
    assert pol.recorded_settings(spec)["overrides"] == SETTINGS
    assert pol.model_file(spec) == folder / fmt.WEIGHTS and pol.policy_label(spec) == "actor"
    assert pol.recorded_settings(f"benchmarl:{folder / fmt.META}")["overrides"] == SETTINGS
    r = cli(["-m", "formation_env", "benchmark", "--policy", spec, "--policy", "baseline", "--variants",
             "OrientedAggregation", "--episodes", "2", "--start", "3", "--workers", "1", "--out",
             str(tmp_path / "b"), "--no-progress"])
    assert r.returncode == 0, r.stderr[-2000:]
    text = (tmp_path / "b" / "summary.md").read_text()
    # both rows at the actor's settings: 0.1 s decisions, 30 decisions = 3 s
    assert "| actor | OrientedAggregation | 0.1 | 30 | 3 | OrientedAggregation-v0 | 3-4 |" in text, text
    assert "| baseline | OrientedAggregation | 0.1 | 30 | 3 | OrientedAggregation-v0 | 3-4 |" in text
    eps = json.loads((tmp_path / "b" / "episodes.json").read_text())["episodes"]
    assert sorted(e["policy"] for e in eps) == ["actor", "actor", "baseline", "baseline"]


def test_the_loader_needs_no_benchmarl(shared):
    _, folder, _ = shared
    code = ("import sys; sys.modules['benchmarl'] = None; sys.modules['torchrl'] = None; "
            "from formation_env import make_config; from formation_env.benchmark.policies import load_policy; "
            "import numpy as np; "
            f"p = load_policy('benchmarl:{folder}', make_config('OrientedAggregation', substeps=10, max_cycles=30)); "
            "print(p.act_batch(np.zeros((1, 6, 42), np.float32)).shape)")
    r = cli(["-c", code])
    assert r.returncode == 0 and r.stdout.strip() == "(1, 6, 2)", r.stderr[-2000:]


def test_bad_exports_are_refused_naming_the_problem_and_run_no_code(shared, tmp_path):
    _, folder, _ = shared
    cfg = make_config("OrientedAggregation", **SETTINGS)
    bad = tmp_path / "bad"
    bad.mkdir()

    def expect(spec, match, config=cfg):
        with pytest.raises(ValueError, match=match):
            pol.load_policy(spec, config)

    expect(f"benchmarl:{tmp_path / 'missing'}", "is not a directory")
    expect("benchmarl:", "needs the folder an export wrote")
    expect(f"benchmarl:{bad}", "has no actor.pt and no actor.json")
    (bad / fmt.META).write_text((folder / fmt.META).read_text())

    class Evil:
        def __reduce__(self):
            return (exec, (f"open({str(tmp_path / 'pwned')!r}, 'w').write('ran')",))

    (bad / fmt.WEIGHTS).write_bytes(pickle.dumps({"weight_0": Evil()}))
    expect(f"benchmarl:{bad}", "is not a weights-only torch file of tensors .UnpicklingError.; nothing in it was run")
    assert not (tmp_path / "pwned").exists()
    state = torch.load(folder / fmt.WEIGHTS, weights_only=True)
    torch.save({k: v for k, v in state.items() if k != "bias_2"}, bad / fmt.WEIGHTS)
    expect(f"benchmarl:{bad}", "must hold the tensors")
    torch.save({**state, "weight_0": state["weight_0"][..., :5]}, bad / fmt.WEIGHTS)
    expect(f"benchmarl:{bad}", r"weight_0 must be a float32 tensor of shape \(16, 42\), got torch.float32 \(16, 5\)")
    torch.save({**state, "bias_0": state["bias_0"] * float("nan")}, bad / fmt.WEIGHTS)
    expect(f"benchmarl:{bad}", "bias_0 holds NaN or infinite values")
    torch.save(state, bad / fmt.WEIGHTS)
    meta = json.loads((folder / fmt.META).read_text())
    for text, match in [
        ("{not json", "is not valid JSON"),
        (json.dumps({**meta, "format": "something else"}), "is not a BenchMARL actor description"),
        (json.dumps({**meta, "version": 7}), "has version 7"),
        (json.dumps({**meta, "extra": 1}), r"unknown key\(s\) \['extra'\]"),
        (json.dumps({**meta, "network": {**meta["network"], "activation": "swish"}}), "network.activation must be"),
        (json.dumps({**meta, "network": {**meta["network"], "sizes": [42, 0, 4]}}), "network.sizes must be"),
        (json.dumps({**meta, "actions": {**meta["actions"], "low": [1.0, 1.0]}}), "high must be above"),
        (json.dumps({**meta, "settings": {**meta["settings"], "overrides": 3}}), "settings.overrides must be"),
        (json.dumps({**meta, "actions": {**meta["actions"], "low": [-1e39, -1.0]}}), "finite in float32"),
        (json.dumps({**meta, "actions": {**meta["actions"], "low": [False, -1.0]}}), "not booleans"),
        (json.dumps({**meta, "network": {**meta["network"], "dropout": 0.1}}), r"network has unknown key\(s\) \['dropout'\]"),
        (json.dumps({**meta, "actions": {**meta["actions"], "clip": 1}}), r"actions has unknown key\(s\) \['clip'\]"),
        (json.dumps({**meta, "network": {**meta["network"], "sizes": [42, 16, 3]}}), "must end with 2 x the action"),
    ]:
        (bad / fmt.META).write_text(text)
        expect(f"benchmarl:{bad}", match)
    # a variant whose robots see more than the actor was trained on (Swarm: 24 robots, 96 numbers each)
    expect(f"benchmarl:{folder}", "takes observations of 42 and gives 2 action components, but Swarm has 96",
           make_config("Swarm"))


def test_the_cli_names_a_bad_export_in_one_line(shared, tmp_path):
    _, folder, _ = shared
    (tmp_path / "evil").mkdir()
    (tmp_path / "evil" / fmt.META).write_text((folder / fmt.META).read_text())
    (tmp_path / "evil" / fmt.WEIGHTS).write_bytes(pickle.dumps({"weight_0": object()}))
    for spec, match in [(f"benchmarl:{tmp_path / 'missing'}", "is not a directory; pass the folder"),
                        (f"benchmarl:{tmp_path / 'evil'}", "is not a weights-only torch file")]:
        r = cli(["-m", "formation_env", "benchmark", "--policy", spec, "--variants", "OrientedAggregation",
                 "--episodes", "1", "--horizon", "2", "--workers", "1", "--out", str(tmp_path / "b"),
                 "--no-progress"])
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
        assert lines[0].startswith("formation-env: error: BenchMARL actor") and match in lines[0], lines[0]


def manual_experiment(tmp_path, use_tanh_normal: bool, activation):
    """A BenchMARL IPPO experiment built with the library's own classes (not our build()), not trained."""
    from benchmarl.algorithms import IppoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from formation_env.integrations.benchmarl import FormationTask

    algo = IppoConfig.get_from_yaml()
    algo.use_tanh_normal = use_tanh_normal
    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_frames = cfg.on_policy_collected_frames_per_batch = 60
    cfg.on_policy_n_envs_per_worker, cfg.on_policy_minibatch_size = 2, 60
    cfg.evaluation, cfg.render, cfg.loggers, cfg.create_json = False, False, [], False
    cfg.save_folder = str(tmp_path)
    model = MlpConfig.get_from_yaml()
    model.num_cells, model.activation_class = [8], activation
    task = FormationTask.ORIENTEDAGGREGATION.get_task({"max_cycles": 30, "render_mode": None})
    return Experiment(task=task, algorithm_config=algo, model_config=model, critic_model_config=model, seed=1,
                      config=cfg)


def test_a_relu_actor_exports_and_acts_as_benchmarl(tmp_path):
    from formation_env.integrations.benchmarl import export_actor

    exp = manual_experiment(tmp_path, True, torch.nn.ReLU)
    folder = export_actor(exp, tmp_path / "relu")  # the settings: the task's config, without render_mode
    meta = json.loads((folder / fmt.META).read_text())
    assert meta["network"]["activation"] == "relu" and meta["settings"]["overrides"] == {"max_cycles": 30}
    td = rollout(exp, steps=10)
    ours = pol.load_policy(f"benchmarl:{folder}", make_config("OrientedAggregation", max_cycles=30)).act_batch(
        td["robot", "observation"].numpy())
    np.testing.assert_array_equal(ours, benchmarl_actions(exp, td))


def test_export_refuses_what_it_cannot_describe(tmp_path):
    from formation_env.integrations.benchmarl import export_actor

    exp = manual_experiment(tmp_path, False, torch.nn.Tanh)  # a plain Normal, clipped by the env: not ours
    with pytest.raises(ValueError, match="supports BenchMARL's TanhNormal actor"):
        export_actor(exp, tmp_path / "normal", {})
    assert not (tmp_path / "normal").exists()
    exp = manual_experiment(tmp_path, True, torch.nn.Softsign)
    with pytest.raises(ValueError, match="activation Softsign.* is not one of"):
        export_actor(exp, tmp_path / "softsign", {})
