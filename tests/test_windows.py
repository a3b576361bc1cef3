"""The window set and the normaliser on hand-made episodes, every window compared with one built by hand: the 99
rows before an episode's first sample are copies of it, a window ends at its own sample, episodes never mix, and
what the networks read is float32."""

from __future__ import annotations

import numpy as np
import pytest

from bipedbc.learning.windows import Normalizer, Split, WindowSet, varying_axes


def _episode(rng, n: int, width: int = 9) -> tuple[np.ndarray, np.ndarray]:
    return (rng.normal(size=(n, width)) * np.arange(1, width + 1)).astype(np.float32), \
        rng.normal(size=(n, 3)).astype(np.float32)


def _by_hand(x: np.ndarray, k: int, window: int) -> np.ndarray:
    """Window ending at sample k of one episode: rows k-window+1 .. k, the ones before the start being row 0."""
    return np.stack([x[max(j, 0)] for j in range(k - window + 1, k + 1)])


@pytest.mark.parametrize("window", [100, 7])
def test_every_window_is_the_last_rows_up_to_its_sample_padded_with_the_first(window):
    rng = np.random.default_rng(3)
    episodes = [_episode(rng, n) for n in (1, 5, 150, 2)]
    split = Split([e[0] for e in episodes], [e[1] for e in episodes], ["a", "b", "c", "d"])
    norm = Normalizer.fit(split)
    ws = WindowSet(split, norm, window=window)
    assert len(ws) == 1 + 5 + 150 + 2 and ws.window == window
    x, y = ws.batch(np.arange(len(ws)))
    assert x.shape == (len(ws), window, 9) and y.shape == (len(ws), 3)
    assert x.dtype == np.float32 and y.dtype == np.float32 and ws.data.dtype == np.float32
    i = 0
    for feats, targs in episodes:
        xn = ((feats.astype(np.float64) - norm.x_mean) / norm.x_std)
        yn = ((targs.astype(np.float64) - norm.y_center) / norm.y_half_range)
        for k in range(len(feats)):
            np.testing.assert_allclose(x[i], _by_hand(xn, k, window), rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(y[i], yn[k], rtol=1e-6, atol=1e-6)
            i += 1


def test_an_empty_split_has_no_windows_and_a_felt_split_has_twelve_columns():
    empty = WindowSet(Split([], [], []), Normalizer(np.zeros(9), np.ones(9), np.zeros(3), np.ones(3)))
    assert len(empty) == 0
    assert empty.data.shape == (0, 9) and empty.targets.shape == (0, 3) and empty.views.shape == (0, 9, 100)
    assert empty.starts.dtype.kind == "i"
    assert empty.data.dtype == empty.targets.dtype == empty.views.dtype == np.float32
    rng = np.random.default_rng(4)
    x, y = _episode(rng, 3, width=12)
    split = Split([x], [y], ["felt"])
    ws = WindowSet(split, Normalizer.fit(split))
    assert ws.batch(np.arange(3))[0].shape == (3, 100, 12)


def test_the_normaliser_z_scores_inputs_and_maps_the_target_range_onto_plus_minus_0_9():
    """Restated: mean and standard deviation (float64, floor 1e-6) per input; targets centred on the middle of
    their training range with half the range at 0.9; a constant target gets the floor, 1e-6 / 0.9."""
    rng = np.random.default_rng(5)
    x = [rng.normal(2.0, 3.0, size=(40, 9)), rng.normal(2.0, 3.0, size=(25, 9))]
    x[0][:, 4] = x[1][:, 4] = 0.25  # a constant input
    y = [rng.uniform(-4.0, 6.0, size=(40, 3)), rng.uniform(-4.0, 6.0, size=(25, 3))]
    y[0][:, 1] = y[1][:, 1] = 29.43  # W_z = m g: constant
    norm = Normalizer.fit(Split(x, y, ["a", "b"]))
    allx, ally = np.concatenate(x), np.concatenate(y)
    std = allx.std(axis=0)
    std[4] = 1e-6
    np.testing.assert_allclose(norm.x_mean, allx.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(norm.x_std, std, rtol=1e-6)
    lo, hi = ally.min(axis=0), ally.max(axis=0)
    half = (hi - lo) / 2 / 0.9
    half[1] = 1e-6 / 0.9
    np.testing.assert_allclose(norm.y_center, (hi + lo) / 2, rtol=1e-6)
    np.testing.assert_allclose(norm.y_half_range, half, rtol=1e-6)
    assert all(a.dtype == np.float32 for a in (norm.x_mean, norm.x_std, norm.y_center, norm.y_half_range))
    scaled = norm.y(ally)
    np.testing.assert_allclose(scaled[:, [0, 2]].min(axis=0), -0.9, rtol=1e-5)
    np.testing.assert_allclose(scaled[:, [0, 2]].max(axis=0), 0.9, rtol=1e-5)
    np.testing.assert_allclose(norm.y_inverse(norm.y(ally)), ally, rtol=1e-5, atol=1e-5)
    assert norm.constant_axes().tolist() == [False, True, False]
    back = Normalizer.from_dict(norm.to_dict())
    for k in ("x_mean", "x_std", "y_center", "y_half_range"):
        np.testing.assert_array_equal(getattr(back, k), getattr(norm, k))
        assert getattr(back, k).dtype == np.float32


def test_a_target_axis_is_constant_at_the_floor_of_its_range_and_varying_just_above():
    """The floor of fit is a half range of 1e-6 (a full range of 2e-6): a float32 jitter of W_z = m g stays far
    below it; a range of 2.01e-6 is a varying axis."""
    base = np.float32(29.43)
    jitter = np.array([base, np.nextafter(base, np.float32(30.0)), base], dtype=np.float32)
    for spread, constant in ((0.0, True), (2.0e-6, True), (2.01e-6, False)):
        y = np.stack([np.array([0.0, 0.0, 0.0]), np.array([1.0, spread, 1.0])]).astype(np.float64)
        norm = Normalizer(np.zeros(9), np.ones(9), np.zeros(3, np.float32),
                          (np.maximum((y.max(0) - y.min(0)) / 2, 1e-6) / 0.9).astype(np.float32))
        assert norm.constant_axes()[1] == constant, spread
    y = np.stack([np.zeros(3), np.ones(3), np.ones(3)]).astype(np.float32)
    y[:, 1] = jitter
    assert not varying_axes(y)[1]


def test_a_split_whose_targets_do_not_match_its_episodes_is_refused():
    rng = np.random.default_rng(6)
    (x1, y1), (x2, _) = _episode(rng, 4), _episode(rng, 5)
    with pytest.raises(ValueError):
        WindowSet(Split([x1, x2], [y1], ["a", "b"]), Normalizer.fit(Split([x1], [y1], ["a"])))
