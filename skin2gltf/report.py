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


def format_quality(report: dict[str, Any]) -> str:
    """A quality report (see :func:`skin2gltf.quality.quality_report`) as a text table."""

    def f(x: Any, spec: str = ".3f") -> str:
        return "n/a" if x is None else format(x, spec)

    cols = ["time", "volume_ratio", "edge_ratio_min", "edge_ratio_max", "edges_outside_share",
            "flipped_triangles", "ring_ratio", "bulge"]
    heads = ["t (s)", "V/V0", "edge min", "edge max", "outside", "flipped", "ring/r", "bulge/r"]
    lines = [f"method {report['method']}", "  ".join(f"{h:>9}" for h in heads)]
    for fr in report["frames"]:
        lines.append("  ".join(f"{f(fr[c], 'd' if c == 'flipped_triangles' else '.3f'):>9}"
                               for c in cols))
    w = report["worst"]
    lines.append(
        f"worst: V/V0 {f(w['volume_ratio_min'])}..{f(w['volume_ratio_max'])}, edges "
        f"{f(w['edge_ratio_min'])}..{f(w['edge_ratio_max'])} ({f(w['edges_outside_share'])} "
        f"outside [0.9, 1.1]), {w['flipped_triangles']} flipped, ring {f(w['ring_ratio_min'])} r,"
        f" bulge {f(w['bulge_max'])} r"
    )
    return "\n".join(lines)
