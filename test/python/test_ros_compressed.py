"""sensor_msgs/CompressedImage as the ZED 2i's driver publishes it through image_transport:
JPEG and PNG colour ("compressed"), 32FC1 and 16UC1 depth ("compressedDepth"); and camera_info
distortion (handled for plumb_bob, a clear error for models the projection cannot invert)."""
import numpy as np
import pytest

pytest.importorskip("rospy")
pytest.importorskip("cv2")
import rospy  # noqa: E402
from sensor_msgs.msg import CameraInfo, CompressedImage  # noqa: E402

from segue.camera import PinholeCamera  # noqa: E402
from segue.ros import conversions as cv  # noqa: E402

STAMP = rospy.Time(12, 500)


def smooth_rgb(h=48, w=64):
    v, u = np.mgrid[0:h, 0:w]
    return np.stack([u * 255 // (w - 1), v * 255 // (h - 1), (u + v) % 256], -1).astype(np.uint8)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8"])
def test_png_round_trip_is_exact_and_rgb_ordered(encoding):
    rgb = smooth_rgb()
    src = rgb if encoding == "rgb8" else rgb[:, :, ::-1].copy()
    msg = cv.compressed_image_to_msg(src, encoding, "zed2i_left_camera_optical_frame", STAMP,
                                     fmt="png")
    assert msg.format == f"{encoding}; png compressed bgr8"
    assert msg.header.stamp == STAMP
    np.testing.assert_array_equal(cv.compressed_rgb_from_msg(msg), rgb)
    np.testing.assert_array_equal(cv.rgb_from_any(msg), rgb)


def test_jpeg_decodes_close_to_the_source_in_rgb_order():
    rgb = smooth_rgb()
    msg = cv.compressed_image_to_msg(rgb, "rgb8", "cam", STAMP, fmt="jpeg", jpeg_quality=95)
    assert msg.format == "rgb8; jpeg compressed bgr8" and len(msg.data) < rgb.nbytes
    out = cv.compressed_rgb_from_msg(msg)
    assert out.shape == rgb.shape and out.dtype == np.uint8
    assert np.abs(out.astype(int) - rgb).mean() < 3.0
    # channel order: a pure red image stays red
    red = np.zeros((16, 16, 3), np.uint8)
    red[..., 0] = 250
    back = cv.compressed_rgb_from_msg(cv.compressed_image_to_msg(red, "rgb8", "c", STAMP))
    assert back[..., 0].min() > 230 and back[..., 2].max() < 20


def test_old_plain_formats_and_mono_are_read():
    rgb = smooth_rgb()
    msg = cv.compressed_image_to_msg(rgb, "rgb8", "cam", STAMP, fmt="png")
    msg.format = "png"  # drivers before image_transport's "<enc>; <fmt> compressed <enc>"
    np.testing.assert_array_equal(cv.compressed_rgb_from_msg(msg), rgb)
    mono = rgb[..., 1].copy()
    m = cv.compressed_image_to_msg(mono, "mono8", "cam", STAMP, fmt="png")
    assert m.format == "mono8; png compressed mono8"
    np.testing.assert_array_equal(cv.compressed_rgb_from_msg(m), np.repeat(mono[..., None], 3, 2))


def test_bad_compressed_images_are_clear_errors():
    msg = CompressedImage(format="rgb8; jpeg compressed bgr8", data=b"\xff\xd8 not a jpeg")
    with pytest.raises(ValueError, match="does not decode"):
        cv.compressed_rgb_from_msg(msg)
    with pytest.raises(ValueError, match="without data"):
        cv.compressed_rgb_from_msg(CompressedImage(format="jpeg", data=b""))
    with pytest.raises(ValueError, match="only JPEG and PNG"):
        cv.compressed_rgb_from_msg(CompressedImage(format="rgb8; theora", data=b"x"))
    depth = cv.compressed_depth_to_msg(np.ones((4, 4), np.float32), "c", STAMP)
    with pytest.raises(ValueError, match="depth image"):
        cv.compressed_rgb_from_msg(depth)


def test_compressed_depth_32fc1_is_within_its_quantisation():
    rng = np.random.default_rng(0)
    d = rng.uniform(0.3, 9.5, (30, 40)).astype(np.float32)
    d[0, 0], d[1, 1], d[2, 2] = np.nan, 0.0, 12.0  # invalid, zero, beyond depth_max 10 m
    msg = cv.compressed_depth_to_msg(d, "zed2i_left_camera_optical_frame", STAMP)
    assert msg.format == "32FC1; compressedDepth png"
    out = cv.depth_from_any(msg)
    assert out.dtype == np.float32 and out.shape == d.shape
    assert np.isnan(out[0, 0]) and np.isnan(out[1, 1]) and np.isnan(out[2, 2])
    ok = np.isfinite(out)
    assert ok.sum() == d.size - 3
    # the inverse-depth step at depth z is about z^2 / (q (q + 1)) with q = 100: < 1 cm at 9.5 m
    err = np.abs(out[ok] - d[ok])
    assert np.all(err <= d[ok] ** 2 / (100 * 101) + 1e-4)


def test_compressed_depth_16uc1_is_millimetres():
    d = np.array([[0.5, 1.234], [np.nan, 9.999]], np.float32)
    msg = cv.compressed_depth_to_msg(d, "c", STAMP, encoding="16UC1")
    assert msg.format == "16UC1; compressedDepth png"
    out = cv.compressed_depth_from_msg(msg)
    np.testing.assert_allclose(out[[0, 0, 1], [0, 1, 1]], [0.5, 1.234, 9.999], atol=5e-4)
    assert np.isnan(out[1, 0])
    with pytest.raises(ValueError, match="RVL"):
        cv.compressed_depth_from_msg(CompressedImage(format="32FC1; compressedDepth rvl",
                                                     data=bytes(msg.data)))
    with pytest.raises(ValueError, match="no image after"):
        cv.compressed_depth_from_msg(CompressedImage(format="32FC1; compressedDepth png",
                                                     data=b"\x00" * 12))


def test_raw_depth_16uc1_mm_and_32fc1_m_agree():
    d = np.array([[0.5, 2.0], [np.nan, 7.25]], np.float32)
    m32 = cv.image_to_msg(d, "32FC1", "c", STAMP)
    mm = np.where(np.isfinite(d), np.round(d * 1000), 0).astype(np.uint16)
    m16 = cv.image_to_msg(mm, "16UC1", "c", STAMP)
    np.testing.assert_allclose(cv.depth_from_any(m16), cv.depth_from_any(m32), equal_nan=True)


def test_camera_info_distortion_is_handled_or_refused():
    cam = PinholeCamera.from_hfov(640, 360, 1.9)
    info = cv.camera_info_to_msg(cam, "c", STAMP)
    info.D = [0.1, -0.05, 0.001, 0.0, 0.0]
    distorted = cv.camera_from_msg(info)
    assert distorted.has_distortion  # plumb_bob: the projection applies it
    p = np.array([[0.3, -0.2, 2.0]])
    uv, front = distorted.project(p)
    assert front.all()
    assert not np.allclose(uv, cam.project(p)[0])  # the distortion moves the pixel
    back = distorted.undistort_pixels(uv)  # and is inverted for depth pixels
    np.testing.assert_allclose(back, p[:, :2] / p[:, 2:], atol=1e-6)
    fisheye = CameraInfo(width=640, height=360, K=list(cam.K.reshape(-1)), D=[0.1, 0, 0, 0],
                         distortion_model="equidistant")
    with pytest.raises(ValueError, match="equidistant"):
        cv.camera_from_msg(fisheye)
