"""The animation: frame selection, a small GIF of two controllers, input checks."""

import math

import numpy as np
import pytest
from PIL import Image

import ripjax
from ripjax.viz.animate import animate, fall_times, frame_indices, render_animation


def test_frame_indices_subsample_to_real_time():
    t = np.arange(5001) * 1e-3
    idx = frame_indices(t, 25)
    assert idx.size == 126 and idx[0] == 0 and idx[-1] == 5000
    np.testing.assert_allclose(np.diff(t[idx]), 0.04, atol=1e-12)
    assert frame_indices(t[:11], 1000).size == 11  # never more frames than samples


@pytest.fixture(scope="module")
def gif(tmp_path_factory, gains):
    path = tmp_path_factory.mktemp("anim") / "a.gif"
    calls = []
    # C1 falls from 0.7 rad, C2 holds (README: boundaries 0.545 and 0.850 rad)
    runs = {name: ripjax.simulate(gains[name], [0.0, 0.7, 0.0, 0.0], t_final=5.0, u_max=10.0)  # the usual kernel
            for name in ("C1", "C2")}
    animate(runs, path, fps=2, dpi=40, u_max=10.0, title="test", progress=lambda d, n: calls.append((d, n)))
    return path, calls, runs


def test_small_gif_of_two_controllers(gif):
    path, calls, _ = gif
    im = Image.open(path)
    assert im.format == "GIF" and im.n_frames == 11 and im.size == (400, 256)
    assert im.info["duration"] == 500  # 2 fps: real time
    assert calls[-1] == (11, 11) and len(calls) == 11
    assert path.stat().st_size < 1_000_000


def test_frames_change_over_time(gif):
    path, _, _ = gif
    im = Image.open(path)
    first = np.asarray(im.convert("RGB"), dtype=float)
    im.seek(im.n_frames - 1)
    last = np.asarray(im.convert("RGB"), dtype=float)
    assert np.abs(first - last).mean() > 1.0


def test_a_trajectory_brings_its_own_verdict(gif):
    """A Trajectory's fall is its verdict's event_time (one verdict everywhere), not one viz derives; the
    (x, u) pair of the same run falls at the first sample with |x2| >= pi, within a step of it."""
    _, _, runs = gif
    c1 = runs["C1"]
    assert int(c1.verdict) != ripjax.closed_loop.HELD  # C1 falls from 0.7 rad
    falls = fall_times(c1.t, runs)
    assert falls["C2"] is None and falls["C1"] == float(c1.event_time)
    pair = fall_times(c1.t, {"C1": (c1.x, c1.u)})["C1"]
    assert abs(pair - float(c1.event_time)) <= 1e-3 + 1e-9


def test_render_checks_its_input(tmp_path):
    t = np.linspace(0, 1, 11)
    x, u = np.zeros((11, 4)), np.zeros(11)
    with pytest.raises(ValueError, match="expected x of shape"):
        render_animation(t, {"a": (x[:5], u)}, tmp_path / "a.gif")
    with pytest.raises(ValueError, match="1 to 3 controllers"):
        render_animation(t, {k: (x, u) for k in "abcd"}, tmp_path / "a.gif")
    with pytest.raises(ValueError, match="fps must be positive"):
        frame_indices(t, 0)
    assert not (tmp_path / "a.gif").exists()


def _red_pixels(frame) -> int:
    rgb = np.asarray(frame.convert("RGB"), dtype=int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(((r > 170) & (r - g > 70) & (r - b > 70)).sum())  # tab:red (214, 39, 40), antialiased text too


def _last_frame(path):
    im = Image.open(path)
    im.seek(im.n_frames - 1)
    return im


def test_a_falling_run_is_marked(tmp_path):
    t = np.linspace(0, 1, 101)
    x = np.zeros((101, 4))
    x[:, 1] = np.linspace(0, 1.2 * math.pi, 101)  # reaches pi at t = 0.84 s (sample 84)
    held = x.copy()
    held[:, 1] = np.linspace(0, 0.9 * math.pi, 101)  # the same swing, stopping short of pi
    assert fall_times(t, {"falls": (x, np.zeros(101)), "holds": (held, np.zeros(101))}) == {
        "falls": pytest.approx(0.84), "holds": None}
    kw = dict(fps=4, dpi=60, params=ripjax.PAPER_PARAMS)
    falls = render_animation(t, {"falls": (x, np.zeros(101))}, tmp_path / "f.gif", **kw)
    holds = render_animation(t, {"holds": (held, np.zeros(101))}, tmp_path / "h.gif", **kw)
    # the last frame (t = 1 s) says "fell at t = 0.84 s" in red: red pixels appear that the first frame
    # lacks; the run that held shows its state in grey to the end (no red appears)
    gain_falls = _red_pixels(_last_frame(falls)) - _red_pixels(Image.open(falls))
    gain_holds = _red_pixels(_last_frame(holds)) - _red_pixels(Image.open(holds))  # the moving rod covers less red
    assert gain_falls > 100 and gain_falls > 3 * abs(gain_holds)
