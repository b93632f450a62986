"""CarRacingFast-v0: the track, the frames against gymnasium's CarRacing-v3, frame stacking
and auto-reset, gymnasium conformance, and the pursuit expert."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

import bcgail.envs  # noqa: F401 - registers the ids
from bcgail.envs import make_vec_env
from bcgail.envs.carracing.env import FRAME_STACK, CarRacingVectorEnv, RaceSim
from bcgail.envs.carracing.compare import compare_frames, driving_actions
from bcgail.envs.carracing.raster import polygon_edges, rasterize_edges
from bcgail.envs.carracing.track import sample_track
from bcgail.experts.pursuit import PursuitDriver, pursuit_actor

ID = "CarRacingFast-v0"


@pytest.mark.parametrize("seed", [0, 7, 123])
def test_track_is_gymnasiums(seed: int) -> None:
    ref = gym.make("CarRacing-v3").unwrapped
    ref.reset(seed=seed)
    track = sample_track(seeding.np_random(seed)[0])
    assert np.array_equal(track.points, np.array(ref.track))
    # gymnasium's road polygons: each tile, then its kerb when it has one.
    ours = []
    for i, quad in enumerate(track.tiles):
        ours.append(quad)
        ours.extend(track.kerbs[track.kerb_tile == i])
    theirs = [np.array(poly) for poly, _ in ref.road_poly]
    assert len(ours) == len(theirs)
    assert all(np.allclose(a, b, atol=1e-9) for a, b in zip(ours, theirs))
    ref.close()


def test_rasterizer_area_is_exact_for_a_rotated_square() -> None:
    # A 10 x 10 square turned by 30 degrees: its coverage sums to its area, every pixel
    # lies in [0, 1], and pixels well inside are fully covered.
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    corners = np.array([(-5, -5), (5, -5), (5, 5), (-5, 5)]) @ np.array([[c, s], [-s, c]])
    edges, sign = polygon_edges((corners + 12.3)[None])
    cov = rasterize_edges(edges, sign[:, None], np.zeros(4, np.int64), 1, 24, 24)[0, ..., 0]
    assert cov.sum() == pytest.approx(100.0, abs=0.05)
    assert cov.min() >= -1e-9 and cov.max() <= 1 + 1e-9
    assert cov[12, 12] == pytest.approx(1.0)


def test_frames_match_gymnasium_within_tolerance() -> None:
    # Same seed, same actions: the same path (bit for bit), and frames that differ by
    # anti-aliasing details only. Measured over 200 steps on seeds 0-2: mean 0.40, above
    # the bottom bar mean 0.15, 99th percentile 3, max 36 (the car's 1-pixel wheels);
    # the reward digits (another font) give the overall max of 192.
    d = compare_frames(seed=1, steps=120)
    assert d.same_path and d.steps == 121
    assert d.mean < 0.6
    assert d.mean_scene < 0.3
    assert d.p99_scene <= 6
    assert d.max_scene <= 60


def test_check_env_and_colour_render() -> None:
    check_env(gym.make(ID).unwrapped, skip_render_check=True)
    env = gym.make(ID, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert obs.shape == (FRAME_STACK, 96, 96) and obs.dtype == np.uint8
    assert frame.shape == (96, 96, 3) and frame.dtype == np.uint8
    gray = np.rint(frame.astype(float) @ np.array([0.299, 0.587, 0.114]))
    assert np.abs(gray - obs[-1]).max() <= 1  # the gray frame is the colour one's luma


def test_frame_stack_and_auto_reset() -> None:
    env = CarRacingVectorEnv(2, max_steps=6)
    obs, _ = env.reset(seed=5)
    assert obs.shape == (2, 4, 96, 96) and obs.dtype == np.uint8
    assert (obs[:, :3] == 0).all() and (obs[:, 3].mean(axis=(1, 2)) > 20).all()
    actions = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (2, 1))
    frames = [obs[:, 3]]
    for t in range(1, 6):
        obs, reward, terminated, truncated, info = env.step(actions)
        frames.append(obs[:, 3])
        assert not truncated.any() and not terminated.any() and "final_obs" not in info
        for k in range(4):  # slot 3 - k holds the frame k steps back, zero before t = 0
            want = frames[t - k] if t - k >= 0 else np.zeros_like(frames[0])
            assert np.array_equal(obs[:, 3 - k], want)
    first_track = [s.track.points.copy() for s in env.sims]
    obs, reward, terminated, truncated, info = env.step(actions)  # step 6: the time limit
    assert truncated.all() and not terminated.any()
    assert info["_final_obs"].all()
    for i in range(2):
        last = info["final_obs"][i]
        assert np.array_equal(last[:3], obs_before_last_step(frames, i))
        assert (obs[i, :3] == 0).all() and obs[i, 3].mean() > 20  # a fresh stack
        assert not np.array_equal(env.sims[i].track.points[:3], first_track[i][:3])
        assert env.sims[i].steps == 0


def obs_before_last_step(frames: list[np.ndarray], i: int) -> np.ndarray:
    """Frames 3, 4, 5 of env ``i``: the older slots of the stack at step 6."""
    return np.stack([frames[3][i], frames[4][i], frames[5][i]])


def test_vector_env_matches_single_env_and_gymnasium_seeding() -> None:
    # Env i of reset(seed=s) plays CarRacing-v3's track of seed s + i, as gym.make does.
    vec = make_vec_env(ID, 2, seed=0)
    assert isinstance(vec, CarRacingVectorEnv)
    vobs, _ = vec.reset(seed=10)
    single = gym.make(ID)
    sobs, _ = single.reset(seed=11)
    assert np.array_equal(vobs[1], sobs)
    for a in driving_actions(30):
        vobs, vr, *_ = vec.step(np.stack([a, a]))
        sobs, sr, *_ = single.step(a)
        assert np.array_equal(vobs[1], sobs) and vr[1] == sr


def _drive(seed: int) -> tuple[float, int, bool]:
    sim = RaceSim()
    sim.reset(seeding.np_random(seed)[0])
    driver, total = PursuitDriver(), 0.0
    for step in range(1, 1001):
        reward, terminated = sim.step(driver.action(sim))
        total += reward
        if terminated:
            return total, step, sim.visited == sim.track.n_tiles
    return total, 1000, False


@pytest.mark.parametrize("seed,expected", [(3, 921.6), (8, 927.5)])
def test_pursuit_expert_laps_fixed_tracks(seed: int, expected: float) -> None:
    # Every tile visited well inside the time limit: return 1000 - 0.1 * steps.
    total, steps, lapped = _drive(seed)
    assert lapped and steps < 800
    assert total == pytest.approx(expected, abs=0.05)


def test_pursuit_actor_drives_the_registered_env() -> None:
    env = gym.make(ID)
    act = pursuit_actor(env)
    obs, _ = env.reset(seed=8)
    total, done, steps = 0.0, False, 0
    while not done:
        obs, reward, terminated, truncated, _ = env.step(act(obs))
        total += reward
        steps += 1
        done = terminated or truncated
    assert terminated and steps == 725  # the same lap as the bare world's
    assert total == pytest.approx(927.5, abs=0.05)
    with pytest.raises(TypeError, match="CarRacingFast-v0"):
        pursuit_actor(gym.make("CartPole-v1"))
