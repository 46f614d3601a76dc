"""The compare viewer's data (rtcompare.report.viewer): what the readout decodes is what was scored."""

import base64
import io
import json

import numpy as np
from PIL import Image

from rtcompare.report import viewer


def test_ssim_planes_round_trip_within_16_bits():
    rng = np.random.default_rng(3)
    ssim = np.clip(rng.normal(0.8, 0.3, (7, 5)), -1.2, 1.0)
    ssim[0, 0], ssim[0, 1] = -1.0, 1.0
    mask = rng.random((7, 5)) > 0.3
    planes = viewer.ssim_planes(ssim, mask)
    assert planes.shape == (21, 5) and planes.dtype == np.uint8
    back, m = viewer.decode_ssim(planes)
    assert np.all(np.abs(back - np.clip(ssim, -1, 1)) <= 1.0 / 65535 + 1e-12)
    assert back[0, 0] == -1.0 and back[0, 1] == 1.0
    assert np.array_equal(m, mask)


def test_data_script_registers_the_png_values(tmp_path):
    img = np.linspace(0, 1, 4 * 6 * 3, dtype=np.float32).reshape(4, 6, 3)
    viewer.write_value_js(tmp_path, "img/s/gl_x.js", img)
    text = (tmp_path / "img/s/gl_x.js").read_text(encoding="utf-8")
    assert text.startswith('RTC.register("img/s/gl_x.js", ')
    payload = json.loads(text[len('RTC.register("img/s/gl_x.js", '):-3])
    assert (payload["kind"], payload["w"], payload["h"], payload["channels"]) == ("value", 6, 4, 3)
    png = base64.b64decode(payload["png"].split(",", 1)[1])
    with Image.open(io.BytesIO(png)) as im:
        assert np.array_equal(np.asarray(im), np.rint(img * 255).astype(np.uint8))
    assert viewer.js_path("img/s/gl_x.png") == "img/s/gl_x.js"
