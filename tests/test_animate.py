"""The animation: frame selection, a small GIF of two controllers, input checks."""

import math

import numpy as np
import pytest
from PIL import Image

import ripjax
from ripjax.errors import InputError
from ripjax.viz.animate import animate, fall_times, frame_indices, render_animation
from ripjax.viz.plots import Run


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
    same run as a Run carries the same time, and as a bare (x, u) pair it is refused."""
    _, _, runs = gif
    c1 = runs["C1"]
    assert int(c1.verdict) != ripjax.closed_loop.HELD  # C1 falls from 0.7 rad
    falls = fall_times(c1.t, runs)
    assert falls["C2"] is None and falls["C1"] == float(c1.event_time)
    assert fall_times(c1.t, {"C1": Run(c1.x, c1.u, c1.event_time)}) == {"C1": float(c1.event_time)}
    with pytest.raises(InputError, match=r"^run 'C1': a run to draw must be a Trajectory or Run\(x, u, event_time\)"
                                         r".*got an \(x, u\) pair: viz does not derive fall times$"):
        fall_times(c1.t, {"C1": (c1.x, c1.u)})


def test_render_checks_its_input(tmp_path):
    t = np.linspace(0, 1, 11)
    x, u = np.zeros((11, 4)), np.zeros(11)
    with pytest.raises(InputError, match=r"^run 'a': a run on 11 time points needs x of shape \(11, 4\)"):
        render_animation(t, {"a": Run(x[:5], u, None)}, tmp_path / "a.gif")
    with pytest.raises(InputError, match="1 to 3 controllers"):
        render_animation(t, {k: Run(x, u, None) for k in "abcd"}, tmp_path / "a.gif")
    with pytest.raises(InputError, match=r"^run 'a': .*got an \(x, u\) pair"):
        render_animation(t, {"a": (x, u)}, tmp_path / "a.gif")
    with pytest.raises(InputError, match="fps must be positive"):
        frame_indices(t, 0)
    assert not (tmp_path / "a.gif").exists()


def _red_pixels(frame) -> int:
    rgb = np.asarray(frame.convert("RGB"), dtype=int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(((r > 170) & (r - g > 70) & (r - b > 70)).sum())  # tab:red (214, 39, 40), antialiased text too


def _frame(path, k):
    im = Image.open(path)
    im.seek(k)
    return im


def test_a_falling_run_is_marked_at_the_time_given(tmp_path):
    """The status "fell at t = ..." appears from the fall time the run brings, not from when |x2| reaches
    pi (0.84 s here): one swing drawn with the fall given at 0.6 s and at 0.9 s (as two verdicts might
    say) is the same picture up to 0.5 s, and at 0.75 s only the first says "fell" (in red)."""
    t = np.linspace(0, 1, 101)
    x = np.zeros((101, 4))
    x[:, 1] = np.linspace(0, 1.2 * math.pi, 101)  # reaches pi at t = 0.84 s (sample 84)
    runs = {"at 0.6 s": Run(x, np.zeros(101), 0.6), "at 0.9 s": Run(x, np.zeros(101), 0.9)}
    assert fall_times(t, runs) == {"at 0.6 s": 0.6, "at 0.9 s": 0.9}
    kw = dict(fps=4, dpi=60, params=ripjax.PAPER_PARAMS)
    early = render_animation(t, {"run": runs["at 0.6 s"]}, tmp_path / "early.gif", **kw)
    late = render_animation(t, {"run": runs["at 0.9 s"]}, tmp_path / "late.gif", **kw)
    rgb = lambda path, k: np.asarray(_frame(path, k).convert("RGB"))  # noqa: E731  frames at t = 0, 0.25, ... 1 s
    assert all(np.array_equal(rgb(early, k), rgb(late, k)) for k in range(3))  # t <= 0.5 s: neither fell yet
    gain = _red_pixels(_frame(early, 3)) - _red_pixels(_frame(late, 3))  # t = 0.75 s: "fell at t = 0.60 s"
    assert gain > 50
    assert abs(_red_pixels(_frame(early, 4)) - _red_pixels(_frame(late, 4))) < gain / 2  # t = 1 s: both fell
