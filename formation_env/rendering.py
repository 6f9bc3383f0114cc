"""Matplotlib rendering: robots with headings, trails, obstacles, the goal path and a ghost formation.

Imported only when rendering is asked for. The figure and its artists are
kept between frames and drawn by blitting: the static background (goal path,
axes) is drawn once, then each frame restores it and draws only the moving
artists. Headless by default (Agg); ``human`` mode opens a window if the
matplotlib backend is interactive.
"""

from __future__ import annotations

import math

import numpy as np

from .core import FormationConfig, FormationWorld

_TRAIL = 2000  # positions kept per robot for the trails (thinned as the episode grows)
_HEADING_LENGTH = 0.33  # [m] heading marker drawn from each robot's centre
# A formation graph's edges are drawn on the ghost up to this many (HugeSwarm's ~2900 would
# be a third of its frame time, as a mesh too dense to read at 480 px); above, its places only.
_MAX_GHOST_EDGES = 1500


class Renderer:
    """Draws env 0 of a :class:`FormationWorld`.

    | method | does |
    |---|---|
    | ``reset(world)`` | clear trails, redraw the background |
    | ``record(world)`` | append the robots' positions to the trails |
    | ``draw(world)`` | the current frame as (H, W, 3) uint8 |
    """

    def __init__(self, config: FormationConfig, human: bool = False, size=(6.0, 6.0), dpi: int = 80,
                 view: tuple[float, float, float, float] | None = None):
        import matplotlib

        if not human:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self.fig)
        else:
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=size, dpi=dpi)
            if matplotlib.get_backend().lower() != "agg":
                plt.show(block=False)
        self.human = human
        self.config = config
        self.view = view
        self.ax = self.fig.add_axes((0.13, 0.08, 0.85, 0.89))
        self._trail = np.zeros((_TRAIL, config.n_agents, 2))
        self._n = 0
        self._stride = 1  # record every _stride-th call; doubled whenever the buffer fills
        self._calls = 0
        self._background = None
        self._build_artists()

    # --------------------------------------------------------------- set-up
    def _extent(self, world: FormationWorld):
        if self.view is not None:
            return self.view
        cfg = self.config
        pts = [world.pose[0, :, :2]]
        if world.has_goal:
            pts.append(world.goal_table[:: max(1, len(world.goal_table) // 200)])
        for o in range(world.parts.shape[1]):
            m = world.part_mask[0, o]
            if m.any():
                pts.append(world.parts[0, o, m][:, 0:2])
                pts.append(world.parts[0, o, m][:, 2:4])
        pts = np.concatenate(pts)
        lo, hi = pts.min(0) - 2.5, pts.max(0) + 2.5
        c, h = (lo + hi) / 2, max(hi - lo) / 2
        c = np.clip(c, np.asarray(cfg.arena_center) - cfg.arena_half_size + h,
                    np.asarray(cfg.arena_center) + cfg.arena_half_size - h) if h < cfg.arena_half_size else c
        return (c[0] - h, c[0] + h, c[1] - h, c[1] + h)

    def _build_artists(self) -> None:
        from matplotlib.collections import LineCollection

        ax = self.ax
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
        (self.path,) = ax.plot([], [], "k--", lw=1.0, alpha=0.7, label="reference")
        self.obstacles = LineCollection([], colors="0.15", linewidths=2.5)
        ax.add_collection(self.obstacles)
        # The per-robot artists are single Line2D paths (segments split by NaN) and marker
        # lines: Agg stamps a marker once per point and strokes one path, where a
        # collection builds and draws a path per item (≈ 10× slower at N = 1000).
        (self.trails,) = ax.plot([], [], color="tab:blue", lw=0.8, alpha=0.6, animated=True)
        (self.ghost,) = ax.plot([], [], "o", ms=9.5, mfc="none", mec="tab:green", alpha=0.5,
                                animated=True)
        # A formation graph's edges, drawn between the ghost's places (none when complete).
        (self.ghost_edges,) = ax.plot([], [], color="tab:green", lw=0.6, alpha=0.35,
                                      animated=True)
        body = dict(ls="none", marker="o", ms=7.75, mec="black", zorder=4, animated=True)
        (self.bodies,) = ax.plot([], [], mfc="white", **body)  # followers
        (self.leader,) = ax.plot([], [], mfc="black", **body)
        (self.failed_bodies,) = ax.plot([], [], mfc=(0.85, 0.2, 0.2), **body)
        # Heading markers: one short segment per robot.
        (self.headings,) = ax.plot([], [], color="tab:red", lw=1.8, zorder=5, animated=True)
        (self.goal,) = ax.plot([], [], "x", color="tab:orange", ms=9, mew=2, animated=True)
        # The variant's name is static (drawn into the background); only the short clock text
        # is laid out each frame, since glyph rendering is most of a frame's cost.
        self.title = ax.text(0.02, 0.97, self.config.name, transform=ax.transAxes, va="top",
                             fontsize=9)
        self.text = ax.text(0.98, 0.97, "", transform=ax.transAxes, va="top", ha="right",
                            fontsize=9, animated=True)
        self._dynamic = [self.trails, self.ghost_edges, self.ghost, self.bodies, self.leader,
                         self.failed_bodies, self.headings, self.goal, self.text, self.obstacles]
        self._obstacle_state = None

    def reset(self, world: FormationWorld) -> None:
        self._n, self._stride, self._calls = 0, 1, 0
        x0, x1, y0, y1 = self._extent(world)
        self.ax.set_xlim(x0, x1)
        self.ax.set_ylim(y0, y1)
        if world.has_goal:
            self.path.set_data(world.goal_table[:, 0], world.goal_table[:, 1])
        else:
            self.path.set_data([], [])
        self._obstacle_state = None
        self.obstacles.set_animated(True)
        self.fig.canvas.draw()
        self._background = self.fig.canvas.copy_from_bbox(self.fig.bbox)
        self.record(world)

    def record(self, world: FormationWorld) -> None:
        """Append the robots' positions; a full buffer keeps every other point, so the
        trails always span the whole episode."""
        self._calls += 1
        if (self._calls - 1) % self._stride:
            return
        if self._n >= _TRAIL:
            self._trail[: _TRAIL // 2] = self._trail[:_TRAIL:2]
            self._n = _TRAIL // 2
            self._stride *= 2
        self._trail[self._n] = world.pose[0, :, :2]
        self._n += 1

    # ---------------------------------------------------------------- frame
    def _update_obstacles(self, world: FormationWorld) -> None:
        active = world.active_obstacles()[0]
        key = active.tobytes()
        if key == self._obstacle_state:
            return
        self._obstacle_state = key
        segs = []
        for o in np.flatnonzero(active):
            for ax_, ay, bx, by, r in world.parts[0, o][world.part_mask[0, o]]:
                if r > 0:
                    t = np.linspace(0, 2 * math.pi, 33)
                    circ = np.stack([ax_ + r * np.cos(t), ay + r * np.sin(t)], -1)
                    segs.append(circ)
                    if abs(bx - ax_) + abs(by - ay) > 0:
                        segs.append(np.stack([bx + r * np.cos(t), by + r * np.sin(t)], -1))
                else:
                    segs.append(np.array([[ax_, ay], [bx, by]]))
        self.obstacles.set_segments(segs)

    def draw(self, world: FormationWorld) -> np.ndarray | None:
        if self._background is None:
            self.reset(world)
        cfg = self.config
        pose = world.pose[0]
        canvas = self.fig.canvas
        canvas.restore_region(self._background)
        n = cfg.n_agents
        # At most ~600 points per trail, and ~60 k over all trails (large swarms).
        step = max(1, self._n // 600, -(-self._n * n // 60_000))
        self.trails.set_data(*_polylines(self._trail[: self._n : step].transpose(1, 0, 2)))
        theta = cfg.theta_ref if cfg.theta_ref is not None else 0.0
        if cfg.theta_ref is None:
            # Without an orientation target, show the ghost at the best-fitting orientation.
            from .core.metrics import formation_heading
            theta = float(formation_heading(pose[None, :, :2], cfg.formation.coords)[0])
            ghost = cfg.formation.coords - cfg.formation.coords.mean(0)
            c, s = math.cos(theta), math.sin(theta)
            ghost = ghost @ np.array([[c, s], [-s, c]]) + pose[:, :2].mean(0)
        else:
            ghost = cfg.formation.placed(pose[0, :2], theta)
        self.ghost.set_data(ghost[:, 0], ghost[:, 1])
        if not cfg.formation.complete and len(cfg.formation.edges) <= _MAX_GHOST_EDGES:
            e = cfg.formation.edges
            self.ghost_edges.set_data(*_polylines(np.stack([ghost[e[:, 0]], ghost[e[:, 1]]], 1)))
        failed = world.failed()[0]
        follower = ~failed
        follower[0] = False
        self.bodies.set_data(pose[follower, 0], pose[follower, 1])
        self.leader.set_data(pose[:1, 0] if not failed[0] else [], pose[:1, 1] if not failed[0] else [])
        self.failed_bodies.set_data(pose[failed, 0], pose[failed, 1])
        tip = pose[:, :2] + _HEADING_LENGTH * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
        self.headings.set_data(*_polylines(np.stack([pose[:, :2], tip], 1)))
        if world.has_goal:
            g = world.goal()[0]
            self.goal.set_data([g[0]], [g[1]])
        self.text.set_text(f"t = {world.time()[0]:6.2f} s")
        self._update_obstacles(world)
        for art in self._dynamic:
            self.ax.draw_artist(art)
        if self.human:
            canvas.blit(self.fig.bbox)
            canvas.flush_events()
        buf = np.asarray(canvas.buffer_rgba())
        return buf[..., :3].copy()

    def close(self) -> None:
        if self.human:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None


def _polylines(lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y of polylines (K, P, 2) as one path: each line followed by a NaN break."""
    K, P = lines.shape[:2]
    out = np.full((K, P + 1, 2), np.nan)
    out[:, :P] = lines
    out = out.reshape(-1, 2)
    return out[:, 0], out[:, 1]


def save_animation(frames: list[np.ndarray], path: str, fps: int = 20) -> str:
    """Write frames (each (H, W, 3) uint8) as a GIF (``.gif``) or MP4 (``.mp4``: the ``video`` extra)."""
    import imageio.v2 as imageio

    if not frames:
        raise ValueError("No frames to write; render at least one frame.")
    if str(path).endswith(".gif"):
        imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    else:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as exc:
            raise ValueError(
                f"Writing {path!r} needs ffmpeg: pip install 'formation-env[video]' "
                "(imageio-ffmpeg), or write a .gif instead."
            ) from exc
        imageio.mimsave(path, frames, fps=fps)
    return str(path)


def record_episode(env, policy, path: str, seed: int = 0, every: int = 10, fps: int = 20,
                   max_frames: int = 400) -> str:
    """Run ``policy`` in a ParallelEnv made with ``render_mode="rgb_array"`` and write a GIF/MP4.

    A frame is kept every ``every`` steps (at most ``max_frames``).
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("record_episode needs an env made with render_mode='rgb_array'.")
    obs, _ = env.reset(seed=seed)
    policy.reset()
    frames = [env.render()]
    k = 0
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
        k += 1
        if k % every == 0 and len(frames) < max_frames:
            frames.append(env.render())
    return save_animation(frames, path, fps)
