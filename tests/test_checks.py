"""course_lib.checks: one rule per convention, and every refusal names the argument."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from course_lib import checks
from course_lib.eventtypes import EVENT_DTYPE

# --------------------------------------------------------------------------
# depth: finite, 0 <= d <= 10 m, 0.0 = missing
# --------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -0.001, 10.001, 1e30, 5e29])
def test_depth_rejects_outside_plausible_range(bad):
    d = np.full((3, 4), 0.8, np.float32)
    d[1, 2] = bad
    with pytest.raises(ValueError, match=r"^depth: .*\(row 1, col 2\).*0 <= d <= 10.0 m"):
        checks.check_depth(d)


def test_depth_float64_just_over_limit_is_refused_though_float32_rounds_it():
    d = np.array([[10.0 + 1e-9]], dtype=np.float64)
    assert np.float32(d[0, 0]) == 10.0
    with pytest.raises(ValueError, match="outside the plausible range"):
        checks.check_depth(d)


def test_depth_accepts_range_ends_and_returns_float32():
    d = np.array([[0.0, 10.0], [0.5, 3.25]], dtype=np.float64)
    out = checks.check_depth(d)
    assert out.dtype == np.float32 and out.shape == (2, 2)
    np.testing.assert_array_equal(out, d.astype(np.float32))
    f32 = d.astype(np.float32)
    assert checks.check_depth(f32) is f32  # no copy when already float32


@pytest.mark.parametrize(
    "bad",
    [np.zeros((2, 2, 1)), np.zeros(4), np.zeros((0, 3)), np.zeros((2, 2), bool), np.zeros((2, 2), complex),
     np.array([["a", "b"]]), "depth", None],
)
def test_depth_rejects_wrong_shape_and_dtype(bad):
    with pytest.raises(ValueError, match=r"^my_depth: expected an \(H, W\) float array of metres"):
        checks.check_depth(bad, name="my_depth")


def test_depth_shape_must_match():
    with pytest.raises(ValueError, match=r"depth: shape \(2, 3\) does not match the image shape \(2, 4\)"):
        checks.check_depth(np.zeros((2, 3)), shape=(2, 4))


def test_depth_millimetres_are_caught_as_implausible():
    with pytest.raises(ValueError, match="plausible range"):
        checks.check_depth(np.full((2, 2), 800, np.uint16))


# --------------------------------------------------------------------------
# rgb, K, plane
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad", [np.zeros((2, 2, 3)), np.zeros((2, 2, 4), np.uint8), np.zeros((2, 2), np.uint8),
            np.zeros((0, 2, 3), np.uint8), [[[0, 0, 0]]], "rgb"],
)
def test_rgb_rejects(bad):
    with pytest.raises(ValueError, match=r"^rgb: expected an \(H, W, 3\) uint8"):
        checks.check_rgb(bad)


def test_rgb_passes_through():
    a = np.zeros((2, 3, 3), np.uint8)
    assert checks.check_rgb(a) is a


def test_K_returns_intrinsics():
    assert checks.check_K(np.array([[400, 0, 10], [0, 300, 20], [0, 0, 1]])) == (400.0, 300.0, 10.0, 20.0)


@pytest.mark.parametrize(
    "bad", ["eye", np.eye(2), np.eye(4), [[1, 0, 0], [0, 1, 0]], np.full((3, 3), np.nan),
            np.diag([np.inf, 1, 1]), np.diag([0.0, 1, 1]), np.diag([1.0, -1, 1]), np.eye(3, dtype=complex),
            {"fx": 1}, [[10**400, 0, 0], [0, 1, 0], [0, 0, 1]], None],
)
def test_K_rejects(bad):
    with pytest.raises(ValueError, match=r"^K: "):
        checks.check_K(bad)


def test_plane_normalises_and_rejects():
    np.testing.assert_allclose(checks.check_plane([0, 3, 4, 5]), [0, 0.6, 0.8, 1.0])
    unit = np.array([0.0, 0.0, 1.0, -0.7])
    np.testing.assert_array_equal(checks.check_plane(unit), unit)
    for bad in ([0, 0, 0, 1], [0, 0, np.nan, 1], [0, 0, 1], "plane", [[0, 0, 1, 0]]):
        with pytest.raises(ValueError, match=r"^plane: "):
            checks.check_plane(bad)


# --------------------------------------------------------------------------
# grasps and scored predictions
# --------------------------------------------------------------------------


def test_grasps_accept_and_empty():
    g = checks.check_grasps([[1, 2, 3, 4, 0.1]])
    assert g.dtype == np.float64 and g.shape == (1, 5)
    assert checks.check_grasps([]).shape == (0, 5)
    assert checks.check_grasps(np.zeros((0, 5))).shape == (0, 5)


@pytest.mark.parametrize(
    "bad,why",
    [([[1, 2, 0, 4, 0]], "w = 0"), ([[1, 2, 3, -4, 0]], "h = -4"), ([[1, 2, np.inf, 4, 0]], "NaN or inf"),
     ([[1, np.nan, 3, 4, 0]], "NaN or inf"), ([[1e200, 2, 3, 4, 0]], "beyond"), ([[1, 2, 3, 4]], "shape"),
     ([1, 2, 3, 4, 0], "shape"), ([[1, 2, 3, 4, 1j]], "real numbers"), ("g", "expected")],
)
def test_grasps_reject(bad, why):
    with pytest.raises(ValueError, match=rf"^grasps: .*{why}"):
        checks.check_grasps(bad)


def test_grasps_error_names_the_row():
    g = np.ones((4, 5))
    g[2, 3] = 0
    with pytest.raises(ValueError, match="row 2"):
        checks.check_grasps(g)


def test_scored_sorted_best_first():
    p = np.array([[0, 0, 4, 2, 0, 0.9], [0, 0, 4, 2, 0, 0.9], [0, 0, 4, 2, 0, -1.0]])
    assert checks.check_scored(p).shape == (3, 6)
    with pytest.raises(ValueError, match="not sorted best first: row 2"):
        checks.check_scored(p[[0, 2, 1]])
    q = p.copy()
    q[1, 5] = np.nan  # a NaN score must not pass as "sorted"
    with pytest.raises(ValueError, match="row 1 contains NaN"):
        checks.check_scored(q)
    with pytest.raises(ValueError, match="predictions: expected an \\(N, 6\\)"):
        checks.check_scored(p[:, :5])


# --------------------------------------------------------------------------
# scalars
# --------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [True, False, np.bool_(True), 3.0, "3", None, 1j])
def test_int_rejects_non_integers(bad):
    with pytest.raises(ValueError, match=r"^n: expected an integer"):
        checks.check_int(bad, "n")


def test_int_bounds_and_huge():
    assert checks.check_int(np.int16(7), "n") == 7 and type(checks.check_int(np.int16(7), "n")) is int
    assert checks.check_int(10**30, "n") == 10**30
    with pytest.raises(ValueError, match=r"n: expected an integer in \[1, 100\], got an integer of 41 digits"):
        checks.check_int(10**40, "n", low=1, high=100)
    with pytest.raises(ValueError, match=r"n: expected an integer <= 5, got 6"):
        checks.check_int(6, "n", high=5)


@pytest.mark.parametrize("bad", [True, np.nan, np.inf, -np.inf, "0.5", None, 10**400, 1j])
def test_float_rejects(bad):
    with pytest.raises(ValueError, match=r"^x: expected a finite number"):
        checks.check_float(bad, "x")


def test_float_bounds():
    assert checks.check_float(3, "x") == 3.0
    with pytest.raises(ValueError, match=r"x: expected a number >= 0, got -1.0"):
        checks.check_float(-1, "x", low=0)
    with pytest.raises(ValueError, match=r"x: expected a number <= 1, got 2.0"):
        checks.check_float(2, "x", high=1)


def test_seed_and_rng():
    assert checks.check_seed(np.uint32(5)) == 5
    for bad in (-1, None, 1.5, True, "0"):
        with pytest.raises(ValueError, match=r"^seed: "):
            checks.check_seed(bad)
    g = np.random.default_rng(3)
    assert checks.as_rng(g) is g
    assert checks.as_rng(3).random() == np.random.default_rng(3).random()
    with pytest.raises(ValueError, match="RandomState"):
        checks.as_rng(np.random.RandomState(0))
    with pytest.raises(ValueError, match="^rng: "):
        checks.as_rng(None, name="rng")


def test_choice():
    assert checks.check_choice("sum", "polarity", ("sum", "split")) == "sum"
    for bad in ("SUM", None, np.array(["sum"]), 1):
        with pytest.raises(ValueError, match=r"^polarity: expected one of \('sum', 'split'\)"):
            checks.check_choice(bad, "polarity", ("sum", "split"))
    with pytest.raises(ValueError):
        checks.check_choice(True, "flag", (1, 2))  # True == 1, but a bool is not the option 1


# --------------------------------------------------------------------------
# sensor size and events
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad,why",
    [([346, 260, 2], "tonic"), ([0, 0], "1..4096"), ("260x346", "string"), ((100000, 100000), "1..4096"),
     ((260,), "1 values"), ((260.0, 346.0), "two integers"), ((True, 346), "two integers"),
     ((-1, 346), "1..4096"), (None, "two integers"), (260, "two integers"), ((4097, 2), "H = 4097")],
)
def test_sensor_size_rejects(bad, why):
    with pytest.raises(ValueError, match=rf"^sensor_size: .*{why}"):
        checks.check_sensor_size(bad)


def test_sensor_size_accepts():
    out = checks.check_sensor_size(np.array([260, 346]))
    assert out == (260, 346) and all(type(v) is int for v in out)
    assert checks.check_sensor_size((1, 4096)) == (1, 4096)


def _ev(rows):
    return np.array(rows, dtype=EVENT_DTYPE)


def test_events_accept_and_pass_through():
    ev = _ev([(0, 345, 259, 1), (0, 0, 0, -1), (7, 3, 4, 1)])
    assert checks.check_events(ev, sensor_size=(260, 346)) is ev
    assert checks.check_events(_ev([])).shape == (0,)


@pytest.mark.parametrize(
    "rows,why",
    [([(5, 0, 0, 1), (4, 0, 0, 1)], r"not sorted by t: ev\['t'\]\[1\] = 4"),
     ([(0, 0, 0, 0)], r"ev\['p'\]\[0\] = 0"),
     ([(0, 346, 0, 1)], r"ev\['x'\]\[0\] = 346 is outside the sensor"),
     ([(0, 400, 0, 1)], r"ev\['x'\]\[0\] = 400"),
     ([(0, 0, 260, 1)], r"ev\['y'\]\[0\] = 260")],
)
def test_events_reject(rows, why):
    with pytest.raises(ValueError, match=why):
        checks.check_events(_ev(rows), sensor_size=(260, 346))


def test_events_unsorted_across_chunk_boundary():
    ev = np.zeros(checks._CHUNK + 10, dtype=EVENT_DTYPE)
    ev["p"] = 1
    ev["t"] = np.arange(ev.size)
    ev["t"][checks._CHUNK] = 0  # the first event of the second chunk goes back in time
    with pytest.raises(ValueError, match=rf"ev\['t'\]\[{checks._CHUNK}\] = 0"):
        checks.check_events(ev)


def test_events_wrong_dtype():
    with pytest.raises(ValueError, match="^ev: expected dtype EVENT_DTYPE"):
        checks.check_events(np.zeros(2, dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "i1")]))
    with pytest.raises(ValueError, match="^ev: expected a structured array"):
        checks.check_events(np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"^ev: expected a 1-D"):
        checks.check_events(np.zeros((2, 2), dtype=EVENT_DTYPE))
    with pytest.raises(ValueError, match=r"^sensor_size: "):
        checks.check_events(_ev([]), sensor_size="260x346")


@given(st.lists(st.tuples(st.integers(0, 100), st.integers(0, 9), st.integers(0, 5), st.sampled_from([-1, 1])),
                max_size=30))
def test_events_property_sorted_in_range_passes(rows):
    ev = np.sort(_ev(rows), order="t", kind="stable")
    assert checks.check_events(ev, sensor_size=(6, 10)) is ev


# --------------------------------------------------------------------------
# samples
# --------------------------------------------------------------------------


def _sample():
    return {
        "rgb": np.zeros((4, 5, 3), np.uint8),
        "depth": np.full((4, 5), 0.7, np.float32),
        "K": np.array([[50.0, 0, 2], [0, 50, 2], [0, 0, 1]]),
        "grasps": np.array([[2.0, 2, 3, 1, 0]]),
        "objects": [{"id": 1, "class": "box", "mask": np.zeros((4, 5), bool)}],
        "events": _ev([(0, 4, 3, 1)]),
        "t_window_us": (0, 10),
        "meta": {"sensor_size": [4, 5]},
    }


def test_sample_valid():
    s = _sample()
    assert checks.check_sample(s) is s


@pytest.mark.parametrize(
    "key,value,why",
    [("depth", np.zeros((4, 6), np.float32), r"sample\['depth'\]: shape"),
     ("depth", np.full((4, 5), np.nan, np.float32), r"sample\['depth'\]: nan"),
     ("K", "eye", r"sample\['K'\]"),
     ("grasps", np.array([[2.0, 2, -3, 1, 0]]), r"sample\['grasps'\]: row 0"),
     ("objects", [{"id": 1, "mask": np.zeros((4, 5), bool)}], r"sample\['objects'\]\[0\]: has no 'class'"),
     ("objects", [{"id": 1, "class": "a", "mask": np.zeros((4, 5))}], r"\['mask'\]: expected an \(H, W\) bool"),
     ("events", _ev([(0, 5, 0, 1)]), r"sample\['events'\]\['x'\]\[0\] = 5"),
     ("t_window_us", (10, 0), r"sample\['t_window_us'\]: t1 = 0 is before"),
     ("t_window_us", "0-10", r"sample\['t_window_us'\]: expected"),
     ("meta", [], r"sample\['meta'\]: expected a dict")],
)
def test_sample_rejects(key, value, why):
    s = _sample()
    s[key] = value
    with pytest.raises(ValueError, match=why):
        checks.check_sample(s)


def test_sample_required_keys():
    s = _sample()
    del s["K"]
    with pytest.raises(ValueError, match=r"sample: has no 'K'"):
        checks.check_sample(s)
    assert checks.check_sample(s, keys=("rgb",)) is s
    with pytest.raises(ValueError, match="sample: expected a sample dict"):
        checks.check_sample([s])
