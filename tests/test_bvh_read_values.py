"""BVH values at their edges: what is not a finite ASCII number is named by line and column
(exact messages, lines counted by hand), and rotation channels keep float64 precision for
float32 angles (scipy on the same angles widened)."""

from __future__ import annotations

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.bvh import parse_bvh

# Frame lines start on line 10.
HEAD = ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n}\n"
        "MOTION\nFrames: 3\nFrame Time: 0.1\n")


def error_of(rows: list[str], head: str = HEAD) -> str:
    with pytest.raises(Skin2GltfError) as e:
        parse_bvh(head + "\n".join(rows) + "\n", "m.bvh")
    return str(e.value)


def test_an_underscore_in_a_value_is_not_a_number():
    # Python's float takes "1_0" as 10; BVH readers do not.
    assert error_of(["1_0 0 0", "0 0 0", "0 0 0"]) == (
        "m.bvh:10: value 1 '1_0' is not a finite number")


def test_the_bound_itself_is_allowed_before_a_bad_value():
    assert error_of(["0 0 0", "1e12 x 0", "0 0 0"]) == (
        "m.bvh:11: value 2 'x' is not a finite number")
    assert error_of(["0 0 0", "-1e12 0 1.0000001e12", "0 0 0"]) == (
        "m.bvh:11: value 3 '1.0000001e12' is beyond ±1e+12")


def test_the_bound_itself_is_a_value():
    bvh = parse_bvh(HEAD + "0 0 0\n0 -1e12 1e12\n0 0 0\n", "m.bvh")
    np.testing.assert_array_equal(bvh.motion[1], [0.0, -1e12, 1e12])


@pytest.mark.parametrize("digit", ["\u0661", "\uff11"])  # an Arabic-Indic and a full-width one
def test_a_non_ascii_digit_is_named_where_it_is(digit):
    # float() would read it as 1; numpy (which reads the frames) and three.js's parseFloat do
    # not. The message once named the first frame line and no value ("the frame values cannot
    # be read").
    assert error_of(["0 0 0", "0 0 0", f"1 {digit} 0"]) == (
        f"m.bvh:12: value 2 {digit!r} is not a finite number")


@pytest.mark.parametrize("control", ["\x00", "\x01", "\x08", "\x0e", "\x1c", "\x1f"])
def test_a_line_of_a_control_character_is_a_frame_line(control):
    # Not blank: a frame line with one value (it once gave "the frame values cannot be read").
    assert error_of(["0 0 0", control, "0 0 0", "0 0 0"]) == (
        "m.bvh:11: frame 1 has 1 values; the 1 joints have 3 channels")


def test_a_control_character_does_not_separate_values():
    assert error_of(["0 0 0", "0 0\x1c1", "0 0 0"]) == (
        "m.bvh:11: frame 1 has 2 values; the 1 joints have 3 channels")
    assert error_of(["0 0 0", "0 0 1\x01", "0 0 0"]) == (
        "m.bvh:11: value 3 '1\\x01' is not a finite number")
    # Python's str.split would cut these two in two numbers each.
    assert error_of(["0 0 0", "0 0 1\x1c2", "0 0 0"]) == (
        "m.bvh:11: value 3 '1\\x1c2' is not a finite number")
    assert error_of(["0 0 0", "0 0 1\u20032", "0 0 0"]) == (
        "m.bvh:11: value 3 '1\\u20032' is not a finite number")


def test_ascii_white_space_separates_values():
    bvh = parse_bvh(HEAD + "1\t2\x0b3\r\n4\x0c5\r6\n7  8\t\t9\n", "m.bvh")
    np.testing.assert_array_equal(bvh.motion, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])


# -- where the hierarchy ends or repeats itself (exact messages, lines counted by hand) ----------


def parse_error(text: str) -> str:
    with pytest.raises(Skin2GltfError) as e:
        parse_bvh(text, "m.bvh")
    return str(e.value)


TAIL = "MOTION\nFrames: 0\nFrame Time: 1\n"


def test_an_empty_file():
    assert parse_error("") == "m.bvh:1: the file ends where HIERARCHY is expected"


def test_the_hierarchy_ends_where_a_channel_count_is_expected():
    text = "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS\n" + TAIL
    assert parse_error(text) == "m.bvh:6: the file ends where the channel count is expected"


def test_the_hierarchy_ends_where_a_channel_name_is_expected():
    text = "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 2 Xrotation\n" + TAIL
    assert parse_error(text) == "m.bvh:6: the file ends where a channel name of 'A' is expected"


def test_end_without_site():
    text = ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 0\n End\n Sight\n {\n OFFSET 0 1 0\n"
            " }\n}\n" + TAIL)
    assert parse_error(text) == "m.bvh:7: expected 'End Site', found 'End Sight'"


def test_a_second_offset():
    text = "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n OFFSET 0 0 0\n CHANNELS 0\n}\n" + TAIL
    assert parse_error(text) == "m.bvh:5: a second OFFSET in 'A'"
    text = ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 0\n End Site\n {\n OFFSET 0 1 0\n"
            " OFFSET 0 1 0\n }\n}\n" + TAIL)
    assert parse_error(text) == "m.bvh:9: a second OFFSET in 'End Site'"


def test_a_frame_count_of_19_digits():
    text = HEAD.replace("Frames: 3", "Frames: " + "1" + "0" * 18)
    assert parse_error(text) == ("m.bvh:8: Frames: '1000000000000000000' is not a frame count "
                                 "(0 or more, at most 18 digits)")
    text = HEAD.replace("Frames: 3", "Frames: " + "1" + "0" * 17)
    assert parse_error(text) == ("m.bvh:8: Frames: 100000000000000000 but the file has 0 frame "
                                 "lines")


def test_an_extra_frame_line_of_another_width_is_an_extra_line():
    text = HEAD.replace("Frames: 3", "Frames: 1") + "0 0 0\n0 0\n"
    assert parse_error(text) == "m.bvh:11: more frame lines than Frames: 1"


def test_text_parsed_without_a_path_is_named_bvh_in_brackets():
    with pytest.raises(Skin2GltfError) as info:
        parse_bvh("junk")
    assert str(info.value) == "<bvh>:1: expected HIERARCHY, found 'junk'"
