"""Throughput of formation-env against MPE2 and VMAS, in one run, on one thread.

    python benchmarks/throughput.py [--quick] [--out results/throughput.json] [--repeats R]

One table is printed and the same rows are written as JSON. Every figure
is the median over ``--repeats`` timed repeats (each ~0.25 s, ~0.06 s with
``--quick``) after a warm-up; rates are

| column | meaning |
|---|---|
| env-steps/s | ``step()`` calls per second × B (envs advanced per second) |
| agent-steps/s | env-steps/s × N |
| ms/step | wall time of one ``step()`` call (all B envs) |
| ratio | this row's agent-steps/s ÷ the peer row's (same B, N) |

Rows (``group``):

* ``single``: the PettingZoo ``ParallelEnv.step()`` of one env, N = 6, the
  paper's obstacle-tracking variant (Π obstacle, observations, rewards,
  infos), against MPE2's newest ``simple_formation`` and ``simple_spread``
  parallel envs at N = 6 (continuous actions), their repeats taken in turn
  (:func:`measure_interleaved`: round after round, one repeat of each), so that a change
  of the host's speed during the run affects all three alike;
* ``batched``: the core ``FormationWorld`` (step + observe + auto-reset) and
  the training ``FormationVecEnv`` (if ``formation_env.vector`` exists and
  stable-baselines3 is installed) at B = 1, 32, 1024, 4096 × N = 6,
  against VMAS on the CPU (torch with one thread) ``navigation`` and
  ``diff_drive`` with 6 agents at the same B;
* ``kernel``: a bare numpy kernel of the pairwise shape gradient and an
  Euler step (what the full env is compared with);
* ``scaling``: the core at N = 24 (all pairs) and N = 200, 1000 in the
  neighbour-limited mode (``neighbours = 8``: each robot observes and is
  rewarded on its 8 nearest others), B = 1, 32;
* ``numpy path``: the same core rows with the numba kernels switched off
  (``formation_env.core.accel.use_numba(False)``), so both paths are on record;
* ``policy``: the scripted baseline's ``act_batch`` (B = 1, 1024) and
  ``act`` (dicts, B = 1) next to the env step it drives;
* ``render``: one ``rgb_array`` frame (ms/frame);
* ``swarm``: the registered large swarms, as the swarm issue measures them: the core
  ``FormationWorld`` of ``HugeSwarm`` (N = 1000 on its Delaunay graph, contacts among the
  8 nearest) at B = 1 and 32, the training ``FormationVecEnv`` of ``LargeSwarm`` (N = 200,
  16 worlds: rows/s = agent-steps/s), ``swarm_policy``'s ``act_batch`` at N = 1000 next to
  that step, and one ``rgb_array`` frame of 1000 robots (``--swarm-only`` runs just these);
* ``variants``: the ``ParallelEnv.step()`` of every registered variant (its own N,
  obstacles, θ_ref, noise, dynamics), with its time relative to the fastest variant
  and its agent-steps/s against MPE2's ``simple_formation``, whose repeats are taken
  in turn with the variant's (``--variants-only`` runs just this group).

The peers are the optional ``compare`` extra (``pip install -e '.[compare]'``,
which ``make bench`` does); a missing one prints ``not installed``
(``--peers-only`` then fails), and an installed MPE2 without the scenario module is an error.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

# One thread for every library, so that the comparison is per core.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from formation_env.core import FormationWorld, accel, make_formation  # noqa: E402
from formation_env.envs.parallel import FormationParallelEnv  # noqa: E402
from formation_env.variants import obstacle_tracking  # noqa: E402

BATCHES = (1, 32, 1024, 4096)
SCALING_N = (24, 200, 1000)
NEIGHBOURS = 8  # the neighbour-limited mode for N >= 200
N_SINGLE = 6


# ------------------------------------------------------------------ timing
def measure(fn, repeats: int, budget: float) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` repeats of about ``budget`` s each."""
    fn()  # warm-up (and first-call allocations)
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-7)
    calls = max(1, int(budget / one))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls)
    return float(np.median(times))


def measure_interleaved(fns, repeats: int, budget: float) -> list[float]:
    """:func:`measure` of several functions, their repeats taken in turn (one repeat of each,
    then the next round), so that a change in the host's speed during the run (seen on this
    shared 2-core host: the same step taking 21 or 35 µs minutes apart) affects them alike."""
    calls = []
    for fn in fns:
        fn()
        t0 = time.perf_counter()
        fn()
        calls.append(max(1, int(budget / max(time.perf_counter() - t0, 1e-7))))
    times = [[] for _ in fns]
    for _ in range(repeats):
        for fn, n, out in zip(fns, calls, times):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            out.append((time.perf_counter() - t0) / n)
    return [float(np.median(t)) for t in times]


def row(group, name, B, N, sec, peer=None, note=""):
    return {"group": group, "name": name, "B": B, "N": N, "ms_per_step": sec * 1e3,
            "env_steps_per_s": B / sec, "agent_steps_per_s": B * N / sec,
            "peer": peer, "ratio": None, "note": note}


def missing(group, name, B, N, why="not installed"):
    return {"group": group, "name": name, "B": B, "N": N, "ms_per_step": None,
            "env_steps_per_s": None, "agent_steps_per_s": None, "peer": None, "ratio": None,
            "note": why}


# ------------------------------------------------------------- our configs
def paper_config(n: int, **kw):
    """The paper's obstacle-tracking variant (Fig. 7a) with an n-robot triangle."""
    if n <= 6:
        return obstacle_tracking(formation=make_formation("triangle", n, spacing=1.0),
                                 max_cycles=10**6, **kw)
    half = max(1.5, 0.5 * np.sqrt(n))  # room to spawn n robots 0.4 m apart
    return obstacle_tracking(
        formation=make_formation("grid", n, spacing=1.0), max_cycles=10**6,
        spawn_half_extent=float(half), arena_half_size=float(4 * half + 12.0), **kw
    )


def world_stepper(cfg, B: int, seed: int = 0):
    world = FormationWorld(cfg, B, seed=seed)
    world.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (8, B, cfg.n_agents, 2))
    k = [0]

    def step():
        res = world.step(actions[k[0] % 8])
        k[0] += 1
        done = res.terminated | res.truncated
        if done.any():
            world.reset(env_ids=np.flatnonzero(done))
        world.observe()

    return step


def path_name() -> str:
    return "numba" if accel.numba_enabled() else "numpy"


def ours_single_step():
    """(row name, step function) of our ParallelEnv in the ``single`` group."""
    env = FormationParallelEnv(paper_config(N_SINGLE))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents}
            for _ in range(8)]
    return f"formation-env ParallelEnv (ObstacleTracking, {path_name()})", cycling_step(env, acts)


def ours_single(repeats, budget):
    name, step = ours_single_step()
    return row("single", name, 1, N_SINGLE, measure(step, repeats, budget))


def single_rows(repeats, budget):
    """The ``single`` group: our ParallelEnv and MPE2's two, timed in turn (interleaved)."""
    steppers = [ours_single_step()] + [mpe2_single_step(m) for m in ("simple_formation",
                                                                     "simple_spread")]
    live = [(name, fn) for name, fn in steppers if fn is not None]
    secs = dict(zip((name for name, _ in live),
                    measure_interleaved([fn for _, fn in live], repeats, budget)))
    return [row("single", name, 1, N_SINGLE, secs[name]) if fn is not None
            else missing("single", name, 1, N_SINGLE) for name, fn in steppers]


def variant_rows(repeats, budget):
    """One row per registered variant: its ParallelEnv step, cycling 8 random joint actions.

    With MPE2 installed, each variant's repeats are taken in turn with MPE2
    ``simple_formation``'s (:func:`measure_interleaved`), and its ratio is to that MPE2
    time, measured in the same minutes (the host's speed changes between the rows of a run).
    """
    from formation_env.registration import make_config
    from formation_env.variants import VARIANTS

    peer_name, peer = mpe2_single_step("simple_formation")
    rows = []
    for name in sorted(VARIANTS):
        env = FormationParallelEnv(make_config(name))
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        acts = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents}
                for _ in range(8)]
        step, N = cycling_step(env, acts), env.config.n_agents
        if peer is None:
            sec, ratio = measure(step, repeats, budget), None
        else:
            sec, peer_sec = measure_interleaved([step, peer], repeats, budget)
            ratio = {f"{peer_name} at {peer_sec * 1e3:.3f} ms (timed in turn)":
                     (N / sec) / (N_SINGLE / peer_sec)}
        rows.append({**row("variants", f"formation-env ParallelEnv ({name}, {path_name()})", 1,
                           N, sec), "ratio": ratio})
    fastest = min(r["ms_per_step"] for r in rows)
    for r in rows:
        r["note"] = f"{r['ms_per_step'] / fastest:.2f}x the fastest variant's step time"
    return rows


def cycling_step(env, acts):
    """A step function for a PettingZoo ParallelEnv that cycles through ``acts``, resetting at episode ends."""
    k = [0]

    def step():
        if not env.agents:
            env.reset()
        env.step(acts[k[0] % len(acts)])
        k[0] += 1

    return step


def mpe2_module(base: str):
    """MPE2's newest ``base_vK`` module (MPE2 bumps the suffix when a scenario changes:
    ``simple_formation_v1`` in 1.1, ``_v2`` in 1.2). None when MPE2 is not installed; a
    ``RuntimeError`` naming what is there when MPE2 is installed without such a module."""
    import importlib
    import importlib.util
    import pkgutil
    import re

    if importlib.util.find_spec("mpe2") is None:
        return None
    import mpe2

    found = sorted(((int(m.group(1)), name) for _, name, _ in pkgutil.iter_modules(mpe2.__path__)
                    if (m := re.fullmatch(rf"{re.escape(base)}_v(\d+)", name))), reverse=True)
    if not found:
        have = sorted(name for _, name, _ in pkgutil.iter_modules(mpe2.__path__))
        raise RuntimeError(f"MPE2 {getattr(mpe2, '__version__', '?')} is installed but has no "
                           f"{base}_v* module (it has {have}); update benchmarks/throughput.py.")
    return importlib.import_module(f"mpe2.{found[0][1]}")


def mpe2_single_step(base: str):
    """(row name, step function) of an MPE2 parallel env at N = 6 (step None: not installed)."""
    mod = mpe2_module(base)
    if mod is None:
        return f"MPE2 {base}", None
    env = mod.parallel_env(N=N_SINGLE, continuous_actions=True, max_cycles=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [{a: rng.uniform(0, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
            for _ in range(8)]
    return f"MPE2 {mod.__name__.split('.')[-1]}", cycling_step(env, acts)


def vmas_rows(batches, repeats, budget):
    """VMAS ``navigation`` and ``diff_drive`` at each batch size."""
    rows = []
    for B in batches:
        rows += [vmas_batched(s, B, repeats, budget) for s in ("navigation", "diff_drive")]
    return rows


def vmas_batched(scenario: str, B: int, repeats, budget):
    name = f"VMAS {scenario} (torch CPU, 1 thread)"
    try:
        import torch
        import vmas
    except ImportError:
        return missing("batched", name, B, N_SINGLE)
    torch.set_num_threads(1)
    env = vmas.make_env(scenario, num_envs=B, device="cpu", continuous_actions=True,
                        n_agents=N_SINGLE, seed=0)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    acts = [[torch.rand(B, env.get_agent_action_size(a), generator=gen) * 2 - 1 for a in env.agents]
            for _ in range(4)]
    k = [0]

    def step():
        env.step(acts[k[0] % 4])
        k[0] += 1

    return row("batched", name, B, N_SINGLE, measure(step, repeats, budget))


def vecenv_batched(B: int, repeats, budget, cfg=None, group="batched", label="SB3"):
    """The training ``FormationVecEnv`` of ``cfg`` (default: the paper's N = 6 scene), B worlds."""
    cfg = cfg or paper_config(N_SINGLE)
    N = cfg.n_agents
    name = f"formation-env FormationVecEnv ({label}, {path_name()})"
    try:
        from formation_env.vector import FormationVecEnv

        env = FormationVecEnv(cfg, n_envs=B, seed=0)
    except (ImportError, ValueError) as exc:
        return missing(group, name, B, N, f"not available: {exc}")
    env.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (8, B * N, 2)).astype(np.float32)
    k = [0]

    def step():
        env.step_async(acts[k[0] % 8])
        env.step_wait()
        k[0] += 1

    return row(group, name, B, N, measure(step, repeats, budget))


def bare_kernel(B: int, N: int, repeats, budget):
    """The pairwise gradient of J_δ and an Euler step, float64 numpy, nothing else."""
    rng = np.random.default_rng(0)
    p = rng.uniform(-3, 3, (B, N, 2))
    d = make_formation("triangle", N, spacing=1.0).distances
    d2 = d * d

    def step():
        off = p[:, None, :, :] - p[:, :, None, :]
        w = np.einsum("bijk,bijk->bij", off, off) - d2
        g = -np.einsum("bijk,bij->bik", off, w)
        p[:] = p - 1e-4 * g

    return row("kernel", "bare numpy pairwise-gradient kernel", B, N, measure(step, repeats, budget))


def scaling_rows(scaling, repeats, budget):
    out = []
    for N in scaling:
        k = None if N < 200 else NEIGHBOURS
        mode = "all pairs" if k is None else f"neighbours={k}"
        for B in (1, 32):
            cfg = paper_config(N, neighbours=k)
            out.append(row("scaling", f"formation-env FormationWorld ({mode}, {path_name()})", B, N,
                           measure(world_stepper(cfg, B), max(1, repeats // 2), budget)))
    return out


def policy_rows(repeats, budget):
    from baselines import PotentialFieldPolicy

    out = []
    cfg = paper_config(N_SINGLE)
    for B in (1, 1024):
        world = FormationWorld(cfg, B, seed=0)
        world.reset()
        obs = world.observe()
        pol = PotentialFieldPolicy(cfg)
        pol.act_batch(obs)
        r = row("policy", "PotentialFieldPolicy.act_batch", B, N_SINGLE,
                measure(lambda pol=pol, obs=obs: pol.act_batch(obs), repeats, budget))
        r["note"] = "policy only"
        out.append(r)
    env = FormationParallelEnv(cfg)
    obs, _ = env.reset(seed=0)
    pol = PotentialFieldPolicy(env)
    out.append(row("policy", "PotentialFieldPolicy.act (dicts)", 1, N_SINGLE,
                   measure(lambda: pol.act(obs), repeats, budget), note="policy only"))
    return out


def swarm_rows(repeats, budget):
    """The ``swarm`` group (see the module docs)."""
    from baselines.potential_field import swarm_policy
    from formation_env.registration import make_config

    huge, large = make_config("HugeSwarm"), make_config("LargeSwarm")
    out = []
    for B in (1, 32):
        out.append(row("swarm", f"formation-env FormationWorld (HugeSwarm, {path_name()})", B,
                       huge.n_agents, measure(world_stepper(huge, B), max(1, repeats // 2), budget)))
    step_ms = out[0]["ms_per_step"]
    r = vecenv_batched(16, max(1, repeats // 2), budget, large, "swarm", "LargeSwarm")
    r["note"] = r["note"] or "agent-steps/s = training rows/s"
    out.append(r)
    world = FormationWorld(huge, 1, seed=0)
    world.reset()
    obs = world.observe()
    pol = swarm_policy(huge)
    pol.act_batch(obs)
    r = row("swarm", "swarm_policy.act_batch (HugeSwarm)", 1, huge.n_agents,
            measure(lambda: pol.act_batch(obs), repeats, budget))
    r["note"] = f"{r['ms_per_step'] / step_ms:.2f}x the HugeSwarm step it drives ({step_ms:.3f} ms)"
    out.append(r)
    # The CBF safety filter on the unlabelled swarm (it observes its 6 nearest robots): once
    # formed, every robot's nominal action meets its barriers (the check only), and from the
    # scattered start, where robots come close.
    from baselines import SafetyFilter

    unl = make_config("UnlabelledHugeSwarm")
    for label, steps in (("formed", 4000), ("start", 0)):
        w = FormationWorld(unl, 1, seed=0)
        w.reset()
        base = swarm_policy(unl)
        for _ in range(steps):
            w.step(base.act_batch(w.observe()))
        o = w.observe()
        a_nom = base.act_batch(o)
        filt = SafetyFilter(swarm_policy(unl), unl)
        filt.filter(o, a_nom)
        t_step = measure(world_stepper(unl, 1), max(1, repeats // 2), budget)
        r = row("swarm", f"SafetyFilter.filter (UnlabelledHugeSwarm, {label})", 1, unl.n_agents,
                measure(lambda f=filt, o=o, a=a_nom: f.filter(o, a), repeats, budget))
        r["note"] = f"{r['ms_per_step'] / (t_step * 1e3):.2f}x the UnlabelledHugeSwarm step ({t_step * 1e3:.3f} ms)"
        out.append(r)
    env = FormationParallelEnv(huge, render_mode="rgb_array")
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.possible_agents}
    for _ in range(20):
        env.step(acts)
    env.render()
    r = row("swarm", "rgb_array frame (HugeSwarm, 1000 robots)", 1, huge.n_agents,
            measure(env.render, max(1, repeats // 2), budget))
    r["note"] = "ms per frame"
    env.close()
    out.append(r)
    return out


def render_row(repeats, budget):
    env = FormationParallelEnv(paper_config(N_SINGLE), render_mode="rgb_array")
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.possible_agents}
    for _ in range(50):
        env.step(acts)
    env.render()
    sec = measure(env.render, repeats, budget)
    env.close()
    r = row("render", "rgb_array frame (ParallelEnv.render)", 1, N_SINGLE, sec)
    r["note"] = "ms per frame"
    return r


# ------------------------------------------------------------------- table
def add_ratios(rows):
    """Ratio of each of our rows to every peer row of the same group, B and N."""
    peers = [r for r in rows if r["name"].startswith(("MPE2", "VMAS")) and r["agent_steps_per_s"]]
    for r in rows:
        if (r["name"].startswith(("MPE2", "VMAS")) or not r["agent_steps_per_s"]
                or r["ratio"] is not None):  # a variant row's: to the MPE2 time taken with it
            continue
        ratios = {p["name"]: r["agent_steps_per_s"] / p["agent_steps_per_s"] for p in peers
                  if p["group"] == r["group"] and p["B"] == r["B"] and p["N"] == r["N"]}
        if ratios:
            r["ratio"] = ratios


def fmt_rate(x):
    if x is None:
        return "-"
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.0f}"


def print_table(rows):
    head = "| group | what | B | N | ms/step | env-steps/s | agent-steps/s | ratio to peers |"
    print(head)
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        ms = "-" if r["ms_per_step"] is None else f"{r['ms_per_step']:.3f}"
        ratio = ""
        if r["ratio"]:
            ratio = "; ".join(f"{v:.1f}x {k.split(' (')[0]}" for k, v in r["ratio"].items())
        elif r["note"]:
            ratio = r["note"]
        print(f"| {r['group']} | {r['name']} | {r['B']} | {r['N']} | {ms} | "
              f"{fmt_rate(r['env_steps_per_s'])} | {fmt_rate(r['agent_steps_per_s'])} | {ratio} |")


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def machine_info():
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "platform": platform.platform()}
    for mod in ("torch", "vmas", "mpe2", "pettingzoo", "numba", "scipy"):
        try:
            m = __import__(mod)
            info[mod] = getattr(m, "__version__", "?")
        except ImportError:
            info[mod] = None
    return info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer, shorter repeats; no B = 4096, N = 1000")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats per row (median)")
    ap.add_argument("--out", default="results/throughput.json", help="where to write the JSON")
    ap.add_argument("--variants-only", action="store_true",
                    help="only the per-variant ParallelEnv rows (each timed in turn with MPE2)")
    ap.add_argument("--swarm-only", action="store_true", help="only the swarm rows")
    ap.add_argument("--peers-only", action="store_true",
                    help="only the rows timed against MPE2 and VMAS (with --quick: CI's check that "
                         "every peer is found)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 7)
    if repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {repeats}.")
    budget = 0.06 if args.quick else 0.25
    batches = BATCHES[:3] if args.quick else BATCHES
    scaling = SCALING_N[:2] if args.quick else SCALING_N

    numba_default = accel.numba_enabled()
    load_before = load_average()
    if args.variants_only:
        rows = variant_rows(repeats, budget)
        add_ratios(rows)
        print_table(rows)
        return
    if args.swarm_only:
        print_table(swarm_rows(repeats, budget))
        return
    if args.peers_only:
        rows = single_rows(repeats, budget)
        rows.append(row("batched", f"formation-env FormationWorld (core, {path_name()})", batches[0],
                        N_SINGLE, measure(world_stepper(paper_config(N_SINGLE), batches[0]),
                                          repeats, budget)))
        rows += vmas_rows(batches[:1], repeats, budget)
        add_ratios(rows)
        print_table(rows)
        absent = [r["name"] for r in rows if r.get("ms_per_step") is None]
        if absent:
            raise SystemExit(f"peers not installed: {', '.join(absent)} (pip install -e '.[compare]')")
        return
    rows = single_rows(repeats, budget)
    for B in batches:
        rows.append(row("batched", f"formation-env FormationWorld (core, {path_name()})", B,
                        N_SINGLE, measure(world_stepper(paper_config(N_SINGLE), B), repeats,
                                          budget)))
        rows.append(vecenv_batched(B, repeats, budget))
        rows += vmas_rows([B], repeats, budget)
    rows.append(bare_kernel(1024, N_SINGLE, repeats, budget))
    rows += scaling_rows(scaling, repeats, budget)
    if numba_default:  # the numpy reference path of the same rows, for the record
        accel.use_numba(False)
        try:
            rows.append(ours_single(repeats, budget))
            for B in batches[:3]:
                rows.append(row("batched", "formation-env FormationWorld (core, numpy)", B,
                                N_SINGLE, measure(world_stepper(paper_config(N_SINGLE), B),
                                                  repeats, budget)))
            rows.append(vecenv_batched(1024, repeats, budget))
            rows += scaling_rows(scaling, repeats, budget)
        finally:
            accel.use_numba(True)
    rows += policy_rows(repeats, budget)
    rows.append(render_row(repeats, budget))
    rows += swarm_rows(repeats, budget)
    rows += variant_rows(repeats, budget)
    add_ratios(rows)
    print_table(rows)
    info = machine_info()
    info["load_before"] = load_before
    info["load_after"] = load_average()
    print(f"\nmachine: {info['cpu']}, {info['cores']} cores; numpy {info['numpy']}, "
          f"numba {info['numba']}, torch {info['torch']}; medians of {repeats} repeats; "
          f"load average {info['load_before']} before, {info['load_after']} after")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": info, "repeats": repeats, "quick": args.quick,
                               "rows": rows}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
