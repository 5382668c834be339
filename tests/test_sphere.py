import numpy as np
import pytest

from popup_cli.errors import InputError
from popup_cli.sphere import (check_equirect_shape, equirect_rays, lonlat2pixel, lonlat2ray,
                              pad_wrap, pixel2lonlat, ray2lonlat, sample_equirect, solid_angle,
                              wrap_neighbours_differ)


def test_pixel_centres_follow_design_formulas():
    h, w = 4, 8
    lon, lat = pixel2lonlat(0, 0, h, w)
    assert lon == pytest.approx(-np.pi + np.pi / 8)
    assert lat == pytest.approx(np.pi / 2 - np.pi / 8)
    i, j = lonlat2pixel(lon, lat, h, w)
    assert (i, j) == pytest.approx((0, 0))


def test_pixel_lonlat_ray_round_trip():
    rng = np.random.default_rng(0)
    i, j = rng.uniform(0, 63, 100), rng.uniform(0, 127, 100)
    lon, lat = pixel2lonlat(i, j, 64, 128)
    lon2, lat2 = ray2lonlat(3.0 * lonlat2ray(lon, lat))
    np.testing.assert_allclose(lon2, lon, atol=1e-12)
    np.testing.assert_allclose(lat2, lat, atol=1e-12)
    i2, j2 = lonlat2pixel(lon2, lat2, 64, 128)
    np.testing.assert_allclose(i2, i, atol=1e-9)
    np.testing.assert_allclose(j2, j, atol=1e-9)


def test_frame_is_y_up_centre_minus_z_right_plus_x():
    np.testing.assert_allclose(lonlat2ray(0.0, 0.0), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(lonlat2ray(np.pi / 2, 0.0), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(lonlat2ray(0.0, np.pi / 2), [0, 1, 0], atol=1e-12)
    rays = equirect_rays(64, 128)
    assert rays[32, 64, 2] < -0.99  # image centre looks along -z
    assert rays[0, 0, 1] > 0.99  # top row looks up
    assert rays[32, 96, 0] > 0.99  # right quarter looks along +x
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1, atol=1e-6)
    assert not rays.flags.writeable


def test_solid_angles_sum_to_sphere_and_shrink_at_poles():
    sa = solid_angle(100, 200)
    assert sa.sum() == pytest.approx(4 * np.pi, rel=1e-12)
    assert sa[0, 0] < sa[50, 0] / 20
    np.testing.assert_allclose(sa, sa[::-1], rtol=1e-10)  # symmetric about the equator


def test_check_equirect_shape_message():
    with pytest.raises(InputError, match=r"W = 2H, got 30x40"):
        check_equirect_shape((30, 40, 3))


def test_bilinear_sampling_wraps_across_the_seam():
    h, w = 8, 16
    img = np.zeros((h, w))
    img[:, 0], img[:, -1] = 10.0, 20.0
    # halfway between the last and the first column centres: lon = ±π
    v = sample_equirect(img, np.array([np.pi - 1e-12]), np.array([0.0]))
    assert v[0] == pytest.approx(15.0)


def test_bilinear_sampling_reproduces_a_smooth_field():
    h, w = 64, 128
    lon, lat = pixel2lonlat(np.arange(h)[:, None], np.arange(w)[None, :], h, w)
    img = np.sin(lat) + 0 * lon
    q = sample_equirect(img, np.array([0.3, -2.0]), np.array([0.2, -0.5]))
    np.testing.assert_allclose(q, np.sin([0.2, -0.5]), atol=2e-3)


def test_masked_bilinear_never_mixes_in_unknown_values():
    img = np.full((8, 16), 2.0)
    valid = np.ones((8, 16), bool)
    img[:, 8], valid[:, 8] = 0.0, False
    lon, lat = pixel2lonlat(np.full(5, 3.5), np.linspace(7, 7.9, 5), 8, 16)
    np.testing.assert_allclose(sample_equirect(img, lon, lat, valid=valid), 2.0)


def test_nearest_sampling_keeps_label_values():
    lab = np.arange(8 * 16).reshape(8, 16).astype(np.int32)
    lon, lat = pixel2lonlat(np.array([2.2]), np.array([15.4]), 8, 16)
    assert sample_equirect(lab, lon, lat, mode="nearest")[0] == lab[2, 15]
    lon, lat = pixel2lonlat(np.array([2.0]), np.array([15.6]), 8, 16)  # wraps to column 0
    assert sample_equirect(lab, lon, lat, mode="nearest")[0] == lab[2, 0]


def test_wrap_aware_neighbourhoods():
    lab = np.zeros((4, 8), int)
    lab[:, 0] = 1
    edge = wrap_neighbours_differ(lab)
    assert edge[:, 0].all() and edge[:, 1].all() and edge[:, 7].all()
    assert not edge[:, 3].any()
    padded = pad_wrap(np.arange(8)[None, :].repeat(2, 0), 1, 2)
    assert padded.shape == (4, 12)
    assert padded[0, :2].tolist() == [6, 7] and padded[0, -2:].tolist() == [0, 1]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_vector_length_is_numpys_norm_to_the_bit(dtype):
    from popup_cli.sphere import vector_length

    rng = np.random.default_rng(3)
    for shape in [(1000, 3), (17, 33, 3), (3,)]:
        v = (rng.standard_normal(shape) * rng.choice([1e-3, 1.0, 1e3], shape[:-1] + (1,))
             ).astype(dtype)
        got, want = vector_length(v), np.linalg.norm(v, axis=-1)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert np.array_equal(got, want)
