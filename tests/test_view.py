"""The browser viewer (python -m farm_warp.view): its frame data against evaluate's numbers for
the same clips, its inputs refused in one line, and the page in a real (headless) Chromium with
both humanoids drawn and the frame slider moving them."""

from __future__ import annotations

import base64
import io
import json
import shutil
import socket
import subprocess
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from farm_warp import view as view_cli
from farm_warp.evaluation import report
from farm_warp.evaluation.rollout import FAIL_MPJPE, evaluate_clips
from farm_warp.policy.files import load_checkpoint, policy_from_checkpoint
from farm_warp.training.checkpoint import checkpoint_config
from farm_warp.viewer.frames import ClipPlayer

BASE = Path(__file__).resolve().parents[1] / "checkpoints" / "base_fast.pt"
CLIPS = ["walk", "spinkick", "jump"]


def _player(label: str, motions) -> ClipPlayer:
    ckpt = load_checkpoint(BASE)
    return ClipPlayer(label, policy_from_checkpoint(ckpt, "cpu"), checkpoint_config(ckpt).env, motions, "cpu")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_frames_are_evaluates_numbers(embedded_library):
    """Each clip played alone in the viewer gives evaluate's result for it, among all the clips;
    its per-frame MPJPE averages to evaluate's, and the failure frame is where MPJPE_g first
    passes the threshold (the step after the last one survived)."""
    motions = embedded_library.select(CLIPS)
    ckpt = load_checkpoint(BASE)
    cfg = checkpoint_config(ckpt)
    policy = policy_from_checkpoint(ckpt, "cpu")
    expected = {r.name: r for r in evaluate_clips(policy, motions, "cpu", env_config=cfg.env)}
    player = _player("base_fast", motions)
    failed = 0
    for clip in CLIPS:  # spinkick and jump: clips base_fast fails, with a failure frame to check
        f = player.play(clip, 1.0)
        r, e = f.result, expected[clip]
        assert (r.success, r.frames, r.survived_frames) == (e.success, e.frames, e.survived_frames), clip
        assert r.mpjpe_g == pytest.approx(e.mpjpe_g, rel=1e-5) and r.mpjpe_l == pytest.approx(e.mpjpe_l, rel=1e-5)
        assert f.frames == r.frames + 1 == len(f.mpjpe_g) + 1
        assert 1000 * f.mpjpe_g.mean() == pytest.approx(e.mpjpe_g, rel=1e-4)
        assert 1000 * f.mpjpe_l.mean() == pytest.approx(e.mpjpe_l, rel=1e-3)
        assert f.mpjpe_g.max() == pytest.approx(e.max_mpjpe_g, rel=1e-5)
        if e.success:
            assert f.fail_frame is None
        else:
            failed += 1
            assert f.fail_frame == e.survived_frames + 1
            assert f.mpjpe_g[f.fail_frame - 1] > FAIL_MPJPE >= f.mpjpe_g[: f.fail_frame - 1].max(initial=0.0)
        assert (f.fall_frame is not None) == e.fell, clip  # evaluation's own fall, frame by frame
        assert f.route is None  # a base policy reports no routes
        assert (f.ref_speed > 0).all()
    assert failed > 0, "the test needs a clip that fails, for its failure frame"
    again = player.play("walk", 1.0)
    np.testing.assert_array_equal(again.sim_pos, player.play("walk", 1.0).sim_pos)  # deterministic
    faster = player.play("walk", 1.5)
    assert faster.frames < again.frames  # the clip played 1.5x faster takes fewer frames


def test_the_clip_list_and_the_speed_replay_the_clip(embedded_library):
    """The page's controls, set as a browser sets them: another clip, another speed, a frame."""
    import viser

    from farm_warp.viewer.app import ClipEntry, ViewerApp

    motions = embedded_library.select(["walk", "run"])
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    entries = [ClipEntry("walk", {"a": (True, 66.0)}), ClipEntry("run")]
    app = ViewerApp([_player("a", motions)], entries, "walk", 1.0, server)
    try:
        app.playing.value = False
        assert app.clip.value == "walk (a ok 66 mm)" and app.frames[0].clip == "walk"
        app.clip.value = "run"
        _wait(lambda: app.frames[0].clip == "run", 60, "choosing a clip did not play it")
        run_frames = app.frames[0].frames
        assert app.frame.max == run_frames - 1
        app.speed.value = 1.5
        _wait(lambda: app.frames[0].speed == 1.5, 60, "a new speed did not replay the clip")
        assert app.frames[0].frames < run_frames
        plays, play = [], app.players[0].play
        app.players[0].play = lambda clip, speed: plays.append(speed) or play(clip, speed)
        with app.lock:  # a play in progress; a drag's values arrive meanwhile, a callback thread each
            drag = [threading.Thread(target=setattr, args=(app.speed, "value", s)) for s in (1.1, 1.2, 1.3, 1.25)]
            for t in drag:
                t.start()
                time.sleep(0.05)
            time.sleep(0.5)
        for t in drag:
            t.join(60)
        assert plays == [app.speed.value] and app.frames[0].speed == app.speed.value, plays  # the last only
        app.players[0].play = play
        app.speed.value = 1.5
        _wait(lambda: app.frames[0].speed == 1.5, 60, "a new speed did not replay the clip")
        app.frame.value = 5
        _wait(lambda: "frame 5/" in app.status.content, 10, "the frame slider did not pose frame 5")
        pelvis = np.array(app.sims[0].bodies[0].position)
        np.testing.assert_allclose(pelvis, app.frames[0].sim_pos[5, 0], atol=1e-6)
    finally:
        app.stop()


def test_an_evaluation_folder_lists_its_clips_worst_first(tmp_path):
    from farm_warp.evaluation.rollout import ClipResult

    def result(name, ok, survived, mpjpe_g):
        return ClipResult(name, "d", 100, ok, not ok, 0.3, mpjpe_g, 30.0, 1.0, 1.0, 1.0, survived)

    rows = [result("a", True, 100, 40.0), result("b", False, 30, 90.0), result("c", True, 100, 80.0)]
    rows.append(result("d", False, 70, float("nan")))
    assert view_cli.worst_first(rows) == ["b", "d", "c", "a"]
    with pytest.raises(ValueError, match="no summary.json"):
        view_cli.from_eval(tmp_path)
    summary = {"checkpoints": {"base": "x.pt"}, "motions": ["m.npz"], "speed": 1.25}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ValueError, match="clips_base.csv is missing"):
        view_cli.from_eval(tmp_path)
    report.write_clip_csv([result("a", False, 4, 50.0)], tmp_path / "clips_base.csv")
    ckpts, specs, speed, table = view_cli.from_eval(tmp_path)
    assert (ckpts, specs, speed) == (["x.pt"], ["m.npz"], 1.25)
    assert view_cli.worst_first(table["base"]) == ["a"]


def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    cases = [
        (["--checkpoint", str(tmp_path / "none.pt")], "none.pt"),
        (["--checkpoint", str(BASE), "--port", str(port)], f"--port {port}: in use"),
        (["--checkpoint", str(BASE), "--speed", "2"], "--speed 2: the viewer plays 1x to 1.5x"),
        (["--checkpoint", str(BASE), "--clip", "walkk", "--port", str(_free_port())], "--clip: "),
        ([], "give --checkpoint CKPT"),
    ]
    try:
        for argv, message in cases:
            assert view_cli.main(argv) == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], (argv, err)
    finally:
        busy.close()


class DevTools:
    """The few Chrome DevTools Protocol commands the browser test needs, over its websocket."""

    def __init__(self, port: int):
        deadline = time.time() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                    pages = [t for t in json.load(r) if t["type"] == "page"]
                if pages:
                    break
            except OSError:
                pass
            if time.time() > deadline:
                raise TimeoutError("Chromium's DevTools did not answer")
            time.sleep(0.5)
        from websockets.sync.client import connect

        self.ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=30)
        self.next_id = 0

    def call(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv(timeout=120))
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})

    def screenshot(self) -> np.ndarray:
        from PIL import Image

        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int32)


def _coloured(image: np.ndarray, colour: tuple[int, int, int], panel: int = 380) -> int:
    """Pixels of the 3D view (the control panel on the right left out) whose hue is ``colour``'s."""
    scene = image[:, : image.shape[1] - panel]
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    if colour[2] > colour[0]:  # blue
        return int(((b > r + 50) & (b > g + 20)).sum())
    return int(((r > b + 70) & (r > g + 30)).sum())  # orange


def _latest(take, good, seconds: float):
    """``take()`` once a second until ``good`` of it, or ``seconds`` passed: the last value taken."""
    deadline = time.time() + seconds
    while not good(value := take()) and time.time() < deadline:
        time.sleep(1.0)
    return value


def _wait(condition, seconds: float, what: str) -> None:
    deadline = time.time() + seconds
    while not condition():
        if time.time() > deadline:
            raise TimeoutError(what)
        time.sleep(0.2)


def test_the_page_shows_both_humanoids_and_the_slider_moves_them(embedded_library, tmp_path):
    """Two checkpoints side by side in headless Chromium: both humanoids (blue, orange) are drawn;
    the frame slider, moved in the browser (the End key), reaches the server and moves the poses.
    Screenshots in the test's folder."""
    chromium = next(filter(None, (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome"))), None)
    if chromium is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; .ci/run installs it)")
    import viser

    from farm_warp.viewer.app import COLOURS, ClipEntry, ViewerApp

    motions = embedded_library.select(["walk"])
    players = [_player("a", motions), _player("b", motions)]
    port, debug = _free_port(), _free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = ViewerApp(players, [ClipEntry("walk")], "walk", 1.0, server)
    app.playing.value = False
    app.frame.value = 0
    app.show(0)
    browser = subprocess.Popen(
        [
            chromium,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--window-size=1280,800",
            f"--remote-debugging-port={debug}",
            f"--user-data-dir={tmp_path / 'chromium'}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        tools = DevTools(debug)
        tools.call("Page.enable")
        tools.call("Page.navigate", url=f"http://127.0.0.1:{port}")
        _wait(lambda: len(server.get_clients()) > 0, 60, "the page did not connect to the viewer")
        sliders = "document.querySelectorAll('[role=slider]').length"
        _wait(lambda: tools.call("Runtime.evaluate", expression=sliders)["result"]["value"] >= 2, 60, "no sliders")
        # the scene's meshes arrive and render (software WebGL: seconds)
        first = _latest(tools.screenshot, lambda image: min(_coloured(image, c) for c in COLOURS[:2]) > 300, 60)
        counts = [_coloured(first, c) for c in COLOURS[:2]]
        Path(tmp_path / "frame0.png").write_bytes(base64.b64decode(tools.call("Page.captureScreenshot")["data"]))
        assert counts[0] > 300, f"the first humanoid (blue) is not drawn within 60 s ({counts[0]} pixels)"
        assert counts[1] > 300, f"the second humanoid (orange) is not drawn within 60 s ({counts[1]} pixels)"
        before = [tuple(b.position) for b in app.sims[0].bodies]
        # the frame slider is the second: focus its thumb and press End (its last frame)
        tools.call("Runtime.evaluate", expression="document.querySelectorAll('[role=slider]')[1].focus()")
        for kind in ("keyDown", "keyUp"):
            tools.call("Input.dispatchKeyEvent", type=kind, key="End", code="End", windowsVirtualKeyCode=35)
        _wait(lambda: int(app.frame.value) == app.frame.max, 30, "the slider's move did not reach the viewer")
        _wait(lambda: [tuple(b.position) for b in app.sims[0].bodies] != before, 10, "the pose did not move")
        changed = lambda image: int((np.abs(image[:, :-380] - first[:, :-380]).sum(-1) > 60).sum())  # noqa: E731
        moved = changed(_latest(tools.screenshot, lambda image: changed(image) > 500, 30))  # the new poses render
        Path(tmp_path / "last.png").write_bytes(base64.b64decode(tools.call("Page.captureScreenshot")["data"]))
        assert moved > 500, f"the drawn pose did not change within 30 s ({moved} pixels)"
    finally:
        browser.terminate()
        browser.wait(timeout=30)
        app.stop()
