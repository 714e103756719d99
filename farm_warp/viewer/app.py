"""The viewer's page on viser: the simulated humanoid(s) and the reference ghost, the playback
controls, the clip list, and the per-frame plots (MPJPE_g and MPJPE_l with the failure frame;
FARM's routes beside the reference's speed)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from farm_warp.evaluation.rollout import FAIL_MPJPE
from farm_warp.viewer.frames import ClipFrames, ClipPlayer
from farm_warp.viewer.geometry import GeomMesh, humanoid_geoms

COLOURS = ((70, 130, 220), (220, 120, 50))  # the first checkpoint, the second
GHOST = (160, 160, 160)
SIDE_BY_SIDE_M = 1.2  # the second humanoid's offset along y when the two stand apart
SPEEDS = (1.0, 1.5)  # the frame-accelerated playback speeds, as FARM trains


@dataclass
class ClipEntry:
    """One clip of the list, with each checkpoint's success and MPJPE_g (mm) from an evaluation
    (--from-eval); the clip on show has its own play's numbers in the status lines."""

    name: str
    scores: dict[str, tuple[bool, float | None]] = field(default_factory=dict)

    def option(self) -> str:
        if not self.scores:
            return self.name
        parts = []
        for label, (ok, g) in self.scores.items():
            mm = "" if g is None else f" {g:.0f} mm"
            parts.append(f"{label} {'ok' if ok else 'FAIL'}{mm}")
        return f"{self.name} ({', '.join(parts)})"


class Humanoid:
    """One humanoid in the scene: a frame per body with its geoms as meshes under it."""

    def __init__(self, server, name: str, geoms: list[GeomMesh], colour, opacity: float | None = None):
        self.name = name
        self.bodies = []
        for b in range(max(g.body for g in geoms) + 1):
            self.bodies.append(server.scene.add_frame(f"/{name}/body{b}", show_axes=False))
        for k, g in enumerate(geoms):
            server.scene.add_mesh_simple(
                f"/{name}/body{g.body}/geom{k}",
                g.vertices,
                g.faces,
                color=colour,
                opacity=opacity,
                position=tuple(g.position),
                wxyz=tuple(g.wxyz),
            )

    def set_pose(self, pos: np.ndarray, quat_xyzw: np.ndarray, offset: np.ndarray) -> None:
        for b, frame in enumerate(self.bodies):
            frame.position = tuple(pos[b] + offset)
            x, y, z, w = quat_xyzw[b]
            frame.wxyz = (w, x, y, z)


class ViewerApp:
    """The page: ``players`` (one or two checkpoints) on the clips of ``entries``."""

    def __init__(self, players: list[ClipPlayer], entries: list[ClipEntry], clip: str, speed: float, server):
        self.players, self.entries, self.server = players, {e.name: e for e in entries}, server
        self.lock = threading.RLock()  # callbacks may run inside a load or a show
        self.frames: list[ClipFrames] = []
        server.scene.add_grid("/ground", width=20.0, height=20.0, cell_size=0.5)
        server.initial_camera.position = (2.2, -3.2, 1.6)  # beside the first humanoid's start, at chest height
        server.initial_camera.look_at = (0.0, 0.4 * (len(players) - 1), 0.8)
        geoms = humanoid_geoms()  # read from the MJCF once, drawn for every humanoid
        self.sims = [Humanoid(server, f"sim{i}", geoms, COLOURS[i]) for i in range(len(players))]
        self.ghosts = [Humanoid(server, f"ref{i}", geoms, GHOST, opacity=0.35) for i in range(len(players))]
        gui = server.gui
        self.clip = gui.add_dropdown("clip", [e.option() for e in entries], initial_value=self.entries[clip].option())
        self.speed = gui.add_slider("speed (x)", SPEEDS[0], SPEEDS[1], 0.05, float(np.clip(speed, *SPEEDS)))
        self.playing = gui.add_checkbox("play", True)
        self.frame = gui.add_slider("frame", 0, 1, 1, 0)
        self.layout = gui.add_dropdown("two checkpoints", ("side by side", "overlaid"), visible=len(players) > 1)
        self.status = gui.add_markdown("")
        self.frames = [p.play(clip, speed) for p in players]  # the plots start from the first clip's data
        plain_x = {"x": {"time": False}}  # seconds of the clip, not a date
        self.error_plot = gui.add_uplot(
            *self._error_plot_data(), title="MPJPE per frame (mm), time in s", scales=plain_x, aspect=1.6
        )
        self.route_plot = gui.add_uplot(
            *self._route_plot_data(), title="routes, and the reference's speed (m/s)", scales=plain_x, aspect=1.6
        )
        self.route_plot.visible = any(p.routes for p in players)
        self.clip.on_update(lambda _: self.load(self._clip_name(), self.speed.value))
        self.speed.on_update(lambda _: self.load(self._clip_name(), self.speed.value))
        self.frame.on_update(lambda _: self.show(int(self.frame.value)))
        self.layout.on_update(lambda _: self.show(int(self.frame.value)))
        self._refresh(clip)
        self._stop = threading.Event()
        self._loop = threading.Thread(target=self._play_loop, daemon=True)
        self._loop.start()

    def _clip_name(self) -> str:
        """The clip the list shows (its options hold the evaluation's scores, fixed for the session)."""
        return next(name for name, e in self.entries.items() if e.option() == self.clip.value)

    # ---------------------------------------------------------------- data
    def load(self, clip: str, speed: float) -> None:
        """Play ``clip`` at ``speed`` with every checkpoint, then show its first frame. A drag of
        the speed slider sends a value per step, each callback in its own thread: one that the
        controls have moved past while it waited, or that asks for what is shown, plays nothing."""
        with self.lock:
            shown = (self.frames[0].clip, self.frames[0].speed) if self.frames else None
            if (clip, speed) != (self._clip_name(), self.speed.value) or (clip, speed) == shown:
                return
            self.status.content = f"playing **{clip}** at {speed:g}x ..."
            self.frames = [p.play(clip, speed) for p in self.players]
        self._refresh(clip)

    def _refresh(self, clip: str) -> None:
        """The controls and plots for the plays in ``self.frames``, and their first frame shown."""
        with self.lock:
            last = min(f.frames for f in self.frames) - 1
            self.frame.max = max(last, 1)
            self.frame.value = 0
            self.error_plot.data, self.error_plot.series = self._error_plot_data()[:2]
            data, series = self._route_plot_data()[:2]
            self.route_plot.data, self.route_plot.series = data, series
        self.show(0)

    def _error_plot_data(self):
        from viser import uplot

        t = np.arange(1, 1 + (min(len(f.mpjpe_g) for f in self.frames) if self.frames else 1)) / 30.0
        data, series = [t], [uplot.Series(label="time (s)")]
        for i, f in enumerate(self.frames):
            n = len(t)
            colour = "rgb({}, {}, {})".format(*COLOURS[i])
            data += [1000 * f.mpjpe_g[:n], 1000 * f.mpjpe_l[:n]]
            series += [
                uplot.Series(label=f"{f.label} MPJPE_g", stroke=colour, width=2),
                uplot.Series(label=f"{f.label} MPJPE_l", stroke=colour, width=1, dash=(4, 4)),
            ]
        data.append(np.full(len(t), 1000 * FAIL_MPJPE))
        series.append(uplot.Series(label=f"failure ({FAIL_MPJPE:g} m)", stroke="rgb(196, 78, 82)", width=1))
        return tuple(np.asarray(d, dtype=np.float64) for d in data), tuple(series)

    def _route_plot_data(self):
        from viser import uplot

        n = min(len(f.mpjpe_g) for f in self.frames) if self.frames else 1
        t = np.arange(1, n + 1) / 30.0
        data, series = [t], [uplot.Series(label="time (s)")]
        for i, f in enumerate(self.frames):
            if f.route is not None:
                data.append(f.route[:n].astype(np.float64))
                series.append(uplot.Series(label=f"{f.label} route", stroke="rgb({}, {}, {})".format(*COLOURS[i])))
        if self.frames:
            data.append(self.frames[0].ref_speed[:n])
            series.append(uplot.Series(label="reference speed (m/s)", stroke="rgb(120, 120, 120)", dash=(2, 3)))
        return tuple(np.asarray(d, dtype=np.float64) for d in data), tuple(series)

    # ---------------------------------------------------------------- drawing
    def show(self, k: int) -> None:
        """Pose frame ``k`` of every play, and say where it stands."""
        with self.lock:
            if not self.frames:
                return
            apart = len(self.frames) > 1 and self.layout.value == "side by side"
            lines = []
            with self.server.atomic():
                for i, f in enumerate(self.frames):
                    j = min(k, f.frames - 1)
                    offset = np.array([0.0, SIDE_BY_SIDE_M * i if apart else 0.0, 0.0])
                    self.sims[i].set_pose(f.sim_pos[j], f.sim_quat[j], offset)
                    self.ghosts[i].set_pose(f.ref_pos[j], f.ref_quat[j], offset)
                    lines.append(self._line(f, j))
                for g in self.ghosts[1:]:  # overlaid: one ghost serves both
                    for b in g.bodies:
                        b.visible = apart
            self.status.content = "\n\n".join(lines)

    @staticmethod
    def _line(f: ClipFrames, j: int) -> str:
        now = f"{1000 * f.mpjpe_g[j - 1]:.0f} mm" if j > 0 else "start"
        verdict = f"success, MPJPE_g {f.result.mpjpe_g:.0f} mm"
        if f.fail_frame is not None:
            verdict = f"failed at frame {f.fail_frame} ({f.fail_frame / 30:.2f} s)"
        fell = f"; pelvis down at frame {f.fall_frame}" if f.fall_frame is not None else ""
        route = f"; route {int(f.route[j - 1])}" if f.route is not None and j > 0 else ""
        return f"**{f.label}** frame {j}/{f.frames - 1}: MPJPE_g {now}{route}. {verdict}{fell}"

    def _play_loop(self) -> None:
        while not self._stop.is_set():
            time.sleep(1.0 / 30.0)
            if self.playing.value and self.frames:
                k = int(self.frame.value) + 1
                self.frame.value = 0 if k > self.frame.max else k  # its on_update shows the frame

    def stop(self) -> None:
        self._stop.set()
        self._loop.join(timeout=2.0)
        self.server.stop()
