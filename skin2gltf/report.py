"""What ``inspect`` says about a rig: a plain dict, and its text form."""

from __future__ import annotations

from typing import Any

from .rig import Rig, check_rig


def describe(rig: Rig) -> dict[str, Any]:
    """A JSON-ready summary of the rig and every rule it breaks (``problems``)."""
    sk = rig.skeleton
    skin_nodes = set(int(j) for j in rig.skin.joints)
    return {
        "name": rig.name,
        "joints": [
            {"name": sk.names[j], "parent": int(p), "skin_joint": j in skin_nodes}
            for j, p in enumerate(sk.parents)
        ],
        "meshes": [
            {
                "name": m.name,
                "vertices": int(m.positions.shape[0]),
                "triangles": int(m.faces.shape[0]),
                "max_influences": m.max_influences,
            }
            for m in rig.meshes
        ],
        "vertices": sum(int(m.positions.shape[0]) for m in rig.meshes),
        "triangles": sum(int(m.faces.shape[0]) for m in rig.meshes),
        "max_influences": max((m.max_influences for m in rig.meshes), default=0),
        "clips": [
            {
                "name": a.name,
                "duration": a.duration,
                "keys": a.key_count,
                "channels": len(a.channels),
                "interpolations": sorted({c.interpolation for c in a.channels}),
            }
            for a in rig.animations
        ],
        "notes": list(rig.notes),
        "problems": check_rig(rig),
    }


def format_text(info: dict[str, Any]) -> str:
    """The summary as indented text for a terminal."""
    names = [j["name"] for j in info["joints"]]
    lines = [f"rig {info['name']}: {len(names)} joints, {info['vertices']} vertices, "
             f"{info['triangles']} triangles, up to {info['max_influences']} influences"]
    lines.append("joints:")
    for j in info["joints"]:
        parent = names[j["parent"]] if j["parent"] >= 0 else "-"
        lines.append(f"  {j['name']}  (parent {parent})")
    lines.append("meshes:")
    for m in info["meshes"]:
        lines.append(f"  {m['name']}: {m['vertices']} vertices, {m['triangles']} triangles, "
                     f"up to {m['max_influences']} influences")
    lines.append("clips:" if info["clips"] else "clips: none (bind pose)")
    for c in info["clips"]:
        lines.append(f"  {c['name']}: {c['duration']:.4g} s, {c['keys']} keys, "
                     f"{c['channels']} channels ({', '.join(c['interpolations'])})")
    for n in info["notes"]:
        lines.append(f"note: {n}")
    lines.append("problems:" if info["problems"] else "problems: none")
    for p in info["problems"]:
        lines.append(f"  {p}")
    return "\n".join(lines)


def format_quality(report: dict[str, Any], frames: bool = False) -> str:
    """A quality report (see :func:`skin2gltf.quality.quality_report`) as text.

    The summary (worst over the clip) comes first; with ``frames`` a table of every sampled
    frame follows. A metric that does not apply (``None``: the volume of an open mesh, the
    cylinder's ring and bulge on other rigs) is left out of both.
    """
    w = report["worst"]
    n = len(report["frames"])
    parts = []
    if w["volume_ratio_min"] is not None:
        parts.append(f"V/V0 {w['volume_ratio_min']:.3f}..{w['volume_ratio_max']:.3f}")
    if w["edge_ratio_min"] is not None:
        parts.append(f"edges {w['edge_ratio_min']:.3f}..{w['edge_ratio_max']:.3f} "
                     f"({w['edges_outside_share']:.3f} outside [0.9, 1.1])")
    if w["flipped_triangles"] is not None:
        parts.append(f"{w['flipped_triangles']} flipped")
    if w["ring_ratio_min"] is not None:
        parts.append(f"ring {w['ring_ratio_min']:.3f} r")
    if w["bulge_max"] is not None:
        parts.append(f"bulge {w['bulge_max']:.3f} r")
    frame_word = "frame" if n == 1 else "frames"
    lines = [f"method {report['method']}, {n} {frame_word}",
             "worst: " + (", ".join(parts) if parts else "no metric applies")]
    if not frames:
        return "\n".join(lines)
    cols = [("time", "t (s)"), ("volume_ratio", "V/V0"), ("edge_ratio_min", "edge min"),
            ("edge_ratio_max", "edge max"), ("edges_outside_share", "outside"),
            ("flipped_triangles", "flipped"), ("ring_ratio", "ring/r"), ("bulge", "bulge/r")]
    rows = report["frames"]
    cols = [(c, h) for c, h in cols if any(fr[c] is not None for fr in rows)]
    lines.append("  ".join(f"{h:>9}" for _, h in cols))
    for fr in rows:
        lines.append("  ".join(f"{format(fr[c], 'd' if c == 'flipped_triangles' else '.3f'):>9}"
                               for c, _ in cols))
    return "\n".join(lines)
