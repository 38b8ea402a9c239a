import numpy as np

from driftlib.camera import COLOR_RANGES, MarkerTracker, TrackerConfig, VideoSource, mask_preview
from driftlib.emulator import draw_finger, render_video
from driftlib.twin import TwinConfig, draw_restart, simulate_recording


def _track(path):
    source, tracker, out = VideoSource(path), MarkerTracker(), []
    while (item := source.read()) is not None:
        out.append(tracker.update(item[1]))
    source.close()
    return out


def test_tracker_recovers_the_twins_angle_from_video_within_1_deg(tmp_path):
    config = TwinConfig(n_samples=400)
    angle = simulate_recording(draw_restart(config, 4), config, 4)["angle_deg"].to_numpy()
    observations = _track(render_video(angle, tmp_path / "finger.avi"))
    measured = np.array([o.angle_deg for o in observations])
    assert len(measured) == len(angle)
    assert np.isnan(measured[:4]).all()   # the first frames define the rest pose
    # The tracker measures from the rest pose of its first frames.
    reference = np.abs(angle - np.median(angle[:5]))
    ok = ~np.isnan(measured)
    rmse = np.sqrt(np.mean((measured[ok] - reference[ok]) ** 2))
    assert rmse < 1.0, rmse
    assert angle.max() > 40  # the video really bends the finger


def test_occluded_marker_gives_nan_and_a_flag(tmp_path):
    angle = np.concatenate([np.zeros(10), np.linspace(0, 50, 30)])
    observations = _track(render_video(angle, tmp_path / "occluded.avi", occlude_frames=[20, 21]))
    assert [i for i, o in enumerate(observations) if o.missing] == [20, 21]
    assert np.isnan(observations[20].angle_deg) and np.isnan(observations[20].marker_b_px).all()
    assert not np.isnan(observations[22].angle_deg)


def test_red_needs_two_hue_ranges_and_preview_is_saved(tmp_path):
    assert len(COLOR_RANGES["red"]) == 2
    frame = draw_finger(20.0)
    preview = mask_preview(frame, TrackerConfig(), tmp_path / "masks.png")
    assert preview.shape == (frame.shape[0], 3 * frame.shape[1], 3)
    assert (tmp_path / "masks.png").stat().st_size > 0
    # The finger body is red: a red range finds it, a marker range does not.
    tracker = MarkerTracker()
    assert tracker.mask(frame, COLOR_RANGES["red"]).sum() > 0
