"""EXIF and XMP into (and out of) the image files without touching their pixels.

- JPEG: an APP1 ``Exif\\0\\0`` segment and an APP1 XMP segment (``http://ns.adobe.com/xap/1.0/\\0``,
  XMP part 3), after the SOI and the encoder's JFIF APP0, before any other segment.
- PNG: an ``eXIf`` chunk (PNG 3rd edition; the TIFF structure without the ``Exif\\0\\0`` prefix) and
  an ``iTXt`` chunk with keyword ``XML:com.adobe.xmp`` (uncompressed), after IHDR, before IDAT.

The image data segments or chunks are copied byte for byte, so a decoder gives the same pixels.
:func:`read_metadata` is the dataset's own reader of the two blocks (the tests also read them
with exiftool, exifread and pycolmap).
"""

from __future__ import annotations

import struct
import zlib

from ..errors import DatasetError

JPEG_EXIF_ID = b"Exif\x00\x00"
JPEG_XMP_ID = b"http://ns.adobe.com/xap/1.0/\x00"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_XMP_KEYWORD = b"XML:com.adobe.xmp"
APP1_MAX = 65533  # a segment's payload: its 2-byte length counts itself


def _app1(payload: bytes) -> bytes:
    if len(payload) > APP1_MAX:
        raise ValueError(f"APP1 payload of {len(payload)} bytes exceeds {APP1_MAX}")
    return b"\xff\xe1" + struct.pack(">H", len(payload) + 2) + payload


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def with_metadata(data: bytes, exif: bytes, xmp: bytes) -> bytes:
    """``data`` (a JPEG or PNG file) with the EXIF block ``exif`` (``Exif\\0\\0`` + TIFF, as piexif
    dumps it) and the XMP packet ``xmp``; refuses a file that already has either."""
    if not exif.startswith(JPEG_EXIF_ID):
        raise ValueError("exif: expected a block starting with Exif\\0\\0")
    have = read_metadata(data)
    if have != (None, None):
        raise DatasetError("the image already carries EXIF or XMP metadata")
    if data.startswith(PNG_SIGNATURE):
        end_ihdr = 8 + 8 + struct.unpack(">I", data[8:12])[0] + 4
        itxt = PNG_XMP_KEYWORD + b"\x00\x00\x00" + b"\x00" + b"\x00" + xmp
        return data[:end_ihdr] + _chunk(b"eXIf", exif[len(JPEG_EXIF_ID) :]) + _chunk(b"iTXt", itxt) + data[end_ihdr:]
    if data.startswith(b"\xff\xd8"):
        pos = 2
        if data[2:4] == b"\xff\xe0":  # keep the JFIF APP0 first, where JFIF readers look for it
            pos = 4 + struct.unpack(">H", data[4:6])[0]
        return data[:pos] + _app1(exif) + _app1(JPEG_XMP_ID + xmp) + data[pos:]
    raise DatasetError("not a PNG or JPEG file")


def _png_chunks(data: bytes):
    pos = 8
    while pos + 8 <= len(data):
        n = struct.unpack(">I", data[pos : pos + 4])[0]
        kind = data[pos + 4 : pos + 8]
        if pos + 12 + n > len(data):
            raise DatasetError(f"PNG chunk {kind!r} at byte {pos} runs past the end of the file")
        yield kind, data[pos + 8 : pos + 8 + n]
        if kind == b"IEND":
            return
        pos += 12 + n


def _jpeg_segments(data: bytes):
    pos = 2
    while pos + 4 <= len(data) and data[pos] == 0xFF:
        marker = data[pos + 1]
        if marker == 0xDA:  # start of scan: no more metadata segments
            return
        n = struct.unpack(">H", data[pos + 2 : pos + 4])[0]
        if n < 2 or pos + 2 + n > len(data):
            raise DatasetError(f"JPEG segment 0x{marker:02X} at byte {pos} has a bad length {n}")
        yield marker, data[pos + 4 : pos + 2 + n]
        pos += 2 + n


def read_metadata(data: bytes) -> tuple[bytes | None, bytes | None]:
    """(EXIF block with its ``Exif\\0\\0`` prefix, XMP packet) of a JPEG or PNG file; None for each
    it lacks."""
    exif = xmp = None
    if data.startswith(PNG_SIGNATURE):
        for kind, body in _png_chunks(data):
            if kind == b"eXIf" and exif is None:
                exif = JPEG_EXIF_ID + body
            elif kind == b"iTXt" and body.startswith(PNG_XMP_KEYWORD + b"\x00") and xmp is None:
                rest = body[len(PNG_XMP_KEYWORD) + 1 :]
                if rest[0:1] != b"\x00":
                    raise DatasetError("PNG iTXt XMP: compressed packets are not read")
                _, _, tail = rest[2:].partition(b"\x00")  # language tag
                _, _, text = tail.partition(b"\x00")  # translated keyword
                xmp = text
        return exif, xmp
    if data.startswith(b"\xff\xd8"):
        for marker, body in _jpeg_segments(data):
            if marker == 0xE1 and body.startswith(JPEG_EXIF_ID) and exif is None:
                exif = body
            elif marker == 0xE1 and body.startswith(JPEG_XMP_ID) and xmp is None:
                xmp = body[len(JPEG_XMP_ID) :]
        return exif, xmp
    raise DatasetError("not a PNG or JPEG file")
