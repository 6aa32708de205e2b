"""A minimal PDF writer: one page, one 8-bit greyscale image filling it at true scale."""

import zlib

import numpy as np

_POINTS_PER_MM = 72.0 / 25.4


def write_image_pdf(path, image: np.ndarray, width_mm: float, height_mm: float) -> None:
    """Write ``image`` (H, W) uint8 as a single-page PDF of ``width_mm`` × ``height_mm``.

    The page's MediaBox is the size in points (1 pt = 25.4/72 mm) and the image is drawn over
    the whole page, so printing at 100 % ("actual size") reproduces the millimetres exactly.
    The image is stored losslessly (FlateDecode, DeviceGray).
    """
    h, w = image.shape
    width_pt, height_pt = width_mm * _POINTS_PER_MM, height_mm * _POINTS_PER_MM
    data = zlib.compress(np.ascontiguousarray(image, dtype=np.uint8).tobytes(), 6)
    content = f"q {width_pt:.4f} 0 0 {height_pt:.4f} 0 0 cm /Im0 Do Q".encode()
    objects = [
        b"<< /Type /Catalog /Pages 2 0 R >>",
        b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        (
            f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {width_pt:.4f} {height_pt:.4f}] "
            "/Resources << /XObject << /Im0 4 0 R >> >> /Contents 5 0 R >>"
        ).encode(),
        (
            f"<< /Type /XObject /Subtype /Image /Width {w} /Height {h} /ColorSpace /DeviceGray "
            f"/BitsPerComponent 8 /Filter /FlateDecode /Length {len(data)} >>\nstream\n"
        ).encode()
        + data
        + b"\nendstream",
        f"<< /Length {len(content)} >>\nstream\n".encode() + content + b"\nendstream",
    ]
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for number, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{number} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    for offset in offsets:
        out += f"{offset:010d} 00000 n \n".encode()
    out += (
        f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n".encode()
    )
    with open(path, "wb") as f:
        f.write(out)
