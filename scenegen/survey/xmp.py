"""The XMP packet of an :class:`~.tags.ImageTags`: the attitude and accuracy tags of Pix4D's
``Camera`` namespace (http://pix4d.com/camera/1.0/, "Specifications of XMP Camera tags"), which
ODM's reader (``opendm/photo.py``) takes for makes other than DJI, and the make and model in
``tiff:``. Angles in :mod:`.attitude`'s convention (pitch 0 = nadir); accuracies 1 sigma, m and deg.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from .tags import ImageTags

NAMESPACES = {
    "x": "adobe:ns:meta/",
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "Camera": "http://pix4d.com/camera/1.0/",
    "tiff": "http://ns.adobe.com/tiff/1.0/",
}
PACKET_ID = "W5M0MpCehiHzreSzNTczkc9d"  # the fixed id of every XMP packet (XMP part 1, 7.3.2)


def _num(x: float, digits: int) -> str:
    return f"{x:.{digits}f}"


def xmp_packet(t: ImageTags) -> bytes:
    """The packet, UTF-8, with its ``<?xpacket?>`` wrapper; deterministic for a record."""
    cx, cy = t.principal_point_mm
    attrs = {
        "tiff:Make": t.make,
        "tiff:Model": t.model,
        # no Camera:ModelType: ODM would take "perspective" as OpenSfM's k1-k2 model (docs/survey.md)
        "Camera:PerspectiveFocalLength": _num(t.focal_mm, 9),
        "Camera:PrincipalPoint": f"{_num(cx, 9)},{_num(cy, 9)}",
        "Camera:Yaw": _num(t.yaw_deg, 9),
        "Camera:Pitch": _num(t.pitch_deg, 9),
        "Camera:Roll": _num(t.roll_deg, 9),
        "Camera:GPSXYAccuracy": _num(t.sigma_horizontal_m, 6),
        "Camera:GPSZAccuracy": _num(t.sigma_vertical_m, 6),
    }
    ns = " ".join(f"xmlns:{k}={quoteattr(v)}" for k, v in NAMESPACES.items() if k not in ("x", "rdf"))
    body = "\n".join(f"    {k}={quoteattr(v)}" for k, v in attrs.items())
    text = (
        f'<?xpacket begin="\ufeff" id="{PACKET_ID}"?>\n'
        f'<x:xmpmeta xmlns:x="{NAMESPACES["x"]}">\n'
        f' <rdf:RDF xmlns:rdf="{NAMESPACES["rdf"]}">\n'
        f'  <rdf:Description rdf:about="" {ns}\n{body}/>\n'
        " </rdf:RDF>\n"
        "</x:xmpmeta>\n"
        '<?xpacket end="r"?>'
    )
    return text.encode("utf-8")
