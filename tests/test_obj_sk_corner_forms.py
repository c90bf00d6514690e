"""OBJ faces whose corner form (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``) changes are refused,
naming both forms (skin2gltf.io.obj_sk).

Expected messages are written out by hand from the reader's documented wording.
"""

from __future__ import annotations

import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.obj_sk import parse_obj

HEAD = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"  # lines 1-5
CORNER = {"v": "1", "v/vt": "1/1", "v//vn": "1//1", "v/vt/vn": "1/1/1"}
FORMS = list(CORNER)


def face(form: str) -> str:
    c = CORNER[form]
    return f"f {c} {c.replace('1', '2', 1)} {c.replace('1', '3', 1)}\n"


@pytest.mark.parametrize("first", FORMS)
@pytest.mark.parametrize("then", FORMS)
def test_a_change_of_corner_form_names_both_forms(first: str, then: str) -> None:
    text = HEAD + face(first) + "# next\n" + face(then)
    if first == then:
        assert parse_obj(text, "m.obj").faces.shape == (2, 3)
        return
    with pytest.raises(Skin2GltfError) as info:
        parse_obj(text, "m.obj")
    assert str(info.value) == (
        f"m.obj:8: f: corner {CORNER[then]!r} is {then} but the faces before it "
        f"(from line 6) are {first}; glTF needs the same attributes on every vertex"
    )


@pytest.mark.parametrize(("first", "then"),
                         [(a, b) for a in FORMS for b in FORMS if a != b])
def test_a_change_of_corner_form_within_the_first_face(first: str, then: str) -> None:
    # the fault is on the first f line itself: its first corner sets the form
    c = CORNER[then].replace("1", "2", 1)
    text = HEAD + f"f {CORNER[first]} {c} {CORNER[first].replace('1', '3', 1)}\n"
    with pytest.raises(Skin2GltfError) as info:
        parse_obj(text, "m.obj")
    assert str(info.value) == (
        f"m.obj:6: f: corner {c!r} is {then} but the faces before it "
        f"(from line 6) are {first}; glTF needs the same attributes on every vertex"
    )
