"""Storage: PNG is lossless; JPEG at quality q is OpenCV's encoder at q."""

import cv2
import numpy as np
import pytest

from scenegen import storage


@pytest.fixture
def img(rng):
    base = cv2.GaussianBlur(rng.uniform(0, 255, (96, 128, 3)).astype(np.float32), (0, 0), 2.0)
    return np.clip(base, 0, 255).astype(np.uint8)


def test_png_round_trip_is_exact(img):
    assert np.array_equal(storage.decode(storage.encode(img, "png")), img)


@pytest.mark.parametrize("q", [80, 95])
def test_jpeg_is_opencvs_encoder_at_the_quality(img, q):
    data = storage.encode(img, "jpeg", q)
    ok, ref = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])
    assert data == ref.tobytes()
    out = storage.decode(data)
    psnr = 10 * np.log10(255**2 / np.mean((out.astype(float) - img) ** 2))
    assert psnr > 30
    assert len(storage.encode(img, "jpeg", 50)) < len(data)


def test_unknown_format_is_refused(img):
    with pytest.raises(ValueError, match="image format"):
        storage.encode(img, "tiff")
