#!/usr/bin/env python3
"""../shared/peers/render_mitsuba.py with one material more: the schema's smooth dielectric
(inlay's `{"type": "dielectric", "ior": η, "tint": [r, g, b]}`, exterior index 1) as Mitsuba's
`dielectric` plugin (int_ior η, ext_ior 1, specular_transmittance = tint; both renderers scale
refracted radiance by 1/η²). Every other material, the scene, the camera, the map and the timing
are the peer script's own: it is imported and its material tables extended, nothing copied.
Arguments are render_mitsuba.py's."""
import os
import sys

PEERS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "peers")
sys.path.insert(0, os.path.normpath(PEERS))
import render_mitsuba  # noqa: E402
import scene_common  # noqa: E402

_norm_material = scene_common._norm_material
_bsdf_dict = render_mitsuba.bsdf_dict


def norm_material(m):
    if m and m.get("type") == "dielectric":
        m = dict(m)
        m["ior"] = float(m.get("ior", 1.5))
        m["tint"] = [float(v) for v in m.get("tint", [1.0, 1.0, 1.0])]
        m["albedo"] = m["tint"]
        return m
    return _norm_material(m)


def bsdf_dict(m):
    if m["type"] == "dielectric":
        return {"type": "dielectric", "int_ior": m["ior"], "ext_ior": 1.0,
                "specular_transmittance": {"type": "rgb", "value": m["tint"]}}
    return _bsdf_dict(m)


scene_common._norm_material = norm_material
render_mitsuba.bsdf_dict = bsdf_dict
sys.argv[0] = render_mitsuba.__file__
render_mitsuba.main()
