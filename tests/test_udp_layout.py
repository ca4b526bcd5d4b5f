"""The raw UDP layout (GTNET-SKT style): bytes against hand-written big-endian references,
round trips, bad datagrams rejected by reason, and every error of a layout file."""

import math
import re
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.udp_layout import (
    REJECT_REASONS,
    DatagramError,
    Layout,
    LayoutError,
    UdpLayout,
    load_layout,
)

EXAMPLE = Path(__file__).parents[1] / "scenarios" / "udp" / "gtnet-skt.toml"
TO_CONTROLLER = ("sample", "y", "u_applied", "p78", "q78", "v_dc")
TO_PLANT = ("sample", "u")


def layout(*spec: str) -> Layout:
    """``layout("sample:int", "y:float")``."""
    names, types = zip(*(s.split(":") for s in spec), strict=True)
    return Layout(names, types, "to_controller")


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "layout.toml"
    path.write_text(text)
    return path


def load(path: Path) -> UdpLayout:
    return load_layout(path, TO_CONTROLLER, TO_PLANT)


GOOD_PLANT = '[to_plant]\nvalues = [{ name = "sample", type = "int" }, ' \
             '{ name = "u", type = "float" }]\n'


# --- bytes against references written by hand (IEEE-754 / two's complement, big-endian) ---

def test_pack_matches_hand_written_bytes():
    lay = layout("sample:int", "y:float", "u:float", "p78:float")
    data = lay.pack({"sample": -2, "y": 1.0, "u": -2.0, "p78": 0.5})
    assert data == bytes.fromhex("FFFFFFFE" "3F800000" "C0000000" "3F000000")
    assert lay.size == 16 and lay.codec.format == ">ifff"


@pytest.mark.parametrize(("value", "expected"), [
    (1, "00000001"), (0, "00000000"), (-1, "FFFFFFFF"), (258, "00000102"),
    (2**31 - 1, "7FFFFFFF"), (-(2**31), "80000000")])
def test_int32_bytes(value, expected):
    assert layout("sample:int").pack({"sample": value}) == bytes.fromhex(expected)


@pytest.mark.parametrize(("value", "expected"), [
    (0.0, "00000000"), (-0.0, "80000000"), (1.5, "3FC00000"), (-0.25, "BE800000"),
    (100.0, "42C80000"), (2.0**-149, "00000001"), (3.4028234663852886e38, "7F7FFFFF")])
def test_float32_bytes(value, expected):
    assert layout("y:float").pack({"y": value}) == bytes.fromhex(expected)


def test_unpack_hand_written_bytes():
    lay = layout("sample:int", "y:float")
    values = lay.unpack(bytes.fromhex("7FFFFFFF" "BE800000"))
    assert values == {"sample": 2**31 - 1, "y": -0.25}
    assert isinstance(values["sample"], int) and isinstance(values["y"], float)


def test_unpack_takes_any_buffer():
    lay = layout("sample:int", "y:float")
    data = bytes.fromhex("00000003" "3F800000")
    expected = {"sample": 3, "y": 1.0}
    assert lay.unpack(bytearray(data)) == lay.unpack(memoryview(data)) == expected


def test_ints_are_rounded():
    lay = layout("sample:int")
    assert lay.pack({"sample": 2.6}) == bytes.fromhex("00000003")
    assert lay.pack({"sample": -1.6}) == bytes.fromhex("FFFFFFFE")
    assert lay.pack({"sample": 2.5}) == bytes.fromhex("00000002")  # half to even


def test_float64_values_arrive_as_float32():
    lay = layout("y:float")
    assert lay.unpack(lay.pack({"y": 0.1}))["y"] == struct.unpack(">f", bytes.fromhex(
        "3DCCCCCD"))[0]


def test_pack_ignores_other_keys_and_keeps_layout_order():
    lay = layout("y:float", "sample:int")
    data = lay.pack({"sample": 1, "q78": 7.0, "y": 1.0})
    assert data == bytes.fromhex("3F800000" "00000001")


# --- pack refuses what the other end would have to reject ---

@pytest.mark.parametrize("value", [2**31, -(2**31) - 1, 2147483647.5, 1e12, 10**400])
def test_int_out_of_range(value):
    with pytest.raises(ValueError, match=r"'sample'.*int32"):
        layout("y:float", "sample:int").pack({"y": 0.0, "sample": value})


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_int_not_finite(value):
    with pytest.raises(ValueError, match="'sample'"):
        layout("sample:int").pack({"sample": value})


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_float_not_finite(value):
    with pytest.raises(ValueError, match=r"'y' is (nan|inf|-inf)"):
        layout("sample:int", "y:float").pack({"sample": 1, "y": value})


@pytest.mark.parametrize("value", [1e39, -3.5e38, 10**400])
def test_float_beyond_float32(value):
    with pytest.raises(ValueError, match="'y' is beyond float32"):
        layout("y:float").pack({"y": value})


def test_pack_missing_value():
    with pytest.raises(ValueError, match="to_controller: no value for 'y'"):
        layout("sample:int", "y:float").pack({"sample": 1})


# --- unpack rejects by reason ---

@pytest.mark.parametrize("size", [0, 7, 9, 12])
def test_wrong_size_rejected(size):
    with pytest.raises(DatagramError) as err:
        layout("sample:int", "y:float").unpack(bytes(size))
    assert err.value.reason == "size" and str(size) in err.value.detail


@pytest.mark.parametrize("word", ["7FC00000", "FFC00001", "7F800000", "FF800000"])
def test_nonfinite_float_rejected(word):
    with pytest.raises(DatagramError) as err:
        layout("sample:int", "y:float", "u:float").unpack(
            bytes.fromhex("00000001" "3F800000" + word))
    assert err.value.reason == "nonfinite" and "'u'" in err.value.detail


def test_reasons_are_declared_and_errors_are_value_errors():
    assert {"size", "nonfinite"} == set(REJECT_REASONS)
    assert issubclass(DatagramError, ValueError) and issubclass(LayoutError, ValueError)


def test_extreme_ints_are_not_mistaken_for_nonfinite():
    lay = layout(*(f"s{k}:int" for k in range(64)))
    data = bytes.fromhex("7FFFFFFF" * 64)
    assert set(lay.unpack(data).values()) == {2**31 - 1}


# --- round trips ---

float32s = st.floats(width=32, allow_nan=False, allow_infinity=False)
int32s = st.integers(-(2**31), 2**31 - 1)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["int", "float"]), st.data()), min_size=1,
                max_size=64))
def test_round_trip(fields):
    types = tuple(t for t, _ in fields)
    names = tuple(f"v{k}" for k in range(len(types)))
    values = {name: data.draw(int32s if t == "int" else float32s)
              for name, (t, data) in zip(names, fields, strict=True)}
    lay = Layout(names, types)
    data = lay.pack(values)
    assert len(data) == lay.size == 4 * len(names)
    back = lay.unpack(data)
    assert back == values
    # the sign of a zero survives too
    assert all(math.copysign(1, back[n]) == math.copysign(1, values[n]) for n in names)
    assert lay.pack(back) == data


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=8, max_size=8))
def test_any_datagram_of_the_right_size_decodes_or_is_nonfinite(data):
    lay = layout("sample:int", "y:float")
    try:
        values = lay.unpack(data)
    except DatagramError as exc:
        assert exc.reason == "nonfinite"
    else:
        assert lay.pack(values) == data


# --- Layout's own checks ---

@pytest.mark.parametrize(("names", "types", "match"), [
    (("a", "b"), ("int",), "2 names but 1 types"),
    ((), (), "0 values"),
    (tuple(f"v{k}" for k in range(65)), ("float",) * 65, "65 values"),
    (("a", "a"), ("int", "float"), "duplicate"),
    (("a",), ("double",), "unknown types"),
])
def test_layout_checks(names, types, match):
    with pytest.raises(ValueError, match=match):
        Layout(names, types)


def test_layouts_compare_by_names_and_types():
    assert layout("sample:int", "y:float") == layout("sample:int", "y:float")
    assert layout("sample:int", "y:float") != layout("sample:int", "y:int")


# --- the layout file ---

def test_example_file_loads():
    udp = load(EXAMPLE)
    assert udp.source == str(EXAMPLE)
    assert udp.to_controller.names == ("sample", "y", "u_applied", "p78")
    assert udp.to_controller.types == ("int", "float", "float", "float")
    assert udp.to_plant.names == ("sample", "u") and udp.to_plant.types == ("int", "float")
    assert (udp.to_controller.size, udp.to_plant.size) == (16, 8)
    assert udp.to_plant.pack({"sample": 7, "u": -0.5}) == bytes.fromhex("00000007" "BF000000")


def test_path_may_be_a_string(tmp_path):
    path = write(tmp_path, '[to_controller]\nvalues = [{ name = "y", type = "float" }]\n'
                 + GOOD_PLANT)
    assert load_layout(str(path), TO_CONTROLLER, TO_PLANT).source == str(path)


def test_required_names_are_the_callers(tmp_path):
    path = write(tmp_path, '[to_controller]\nvalues = [{ name = "p78", type = "float" }]\n'
                 '[to_plant]\nvalues = [{ name = "sample", type = "int" }]\n')
    udp = load_layout(path, TO_CONTROLLER, TO_PLANT, required_to_controller=(),
                      required_to_plant=("sample",))
    assert udp.to_controller.names == ("p78",) and udp.to_plant.names == ("sample",)


def test_max_values_accepted(tmp_path):
    names = [f"m{k}" for k in range(64)]
    entries = ", ".join(f'{{ name = "{n}", type = "float" }}' for n in names)
    path = write(tmp_path, f"[to_controller]\nvalues = [{entries}]\n" + GOOD_PLANT)
    udp = load_layout(path, names, TO_PLANT, required_to_controller=())
    assert udp.to_controller.size == 256


def _entries(*items: str) -> str:
    return "[to_controller]\nvalues = [" + ", ".join(items) + "]\n" + GOOD_PLANT


Y = '{ name = "y", type = "float" }'
BAD_FILES = [
    ("unknown table", _entries(Y) + "[to_plnat]\nvalues = []\n",
     r"unknown table to_plnat; expected \[to_controller\] and \[to_plant\]"),
    ("no to_plant", '[to_controller]\nvalues = [' + Y + ']\n', r"no \[to_plant\] table"),
    ("no to_controller", GOOD_PLANT, r"no \[to_controller\] table"),
    ("table not a table", 'to_controller = 3\n' + GOOD_PLANT,
     r"\[to_controller\] is not a table"),
    ("missing values", "[to_controller]\n" + GOOD_PLANT, r"\[to_controller\]: missing values"),
    ("unknown key", "[to_controller]\nvalues = [" + Y + ']\nvalue = 1\n' + GOOD_PLANT,
     r"\[to_controller\]: unknown key value"),
    ("values not a list", "[to_controller]\nvalues = 3\n" + GOOD_PLANT,
     r"\[to_controller\]: values must be a non-empty list"),
    ("values empty", _entries(), r"\[to_controller\]: values must be a non-empty list"),
    ("entry not a table", _entries(Y, '"p78"'), r"\[to_controller\] entry 2: expected"),
    ("no name", _entries(Y, '{ type = "float" }'), r"\[to_controller\] entry 2: no name"),
    ("name not a string", _entries('{ name = 3, type = "float" }'),
     r"\[to_controller\] entry 1: no name"),
    ("no type", _entries(Y, '{ name = "p78" }'),
     r"\[to_controller\] entry 2 \('p78'\): type None, expected \"int\" or \"float\""),
    ("unknown type", _entries(Y, '{ name = "p78", type = "double" }'),
     r"entry 2 \('p78'\): type 'double', expected \"int\" or \"float\""),
    ("unknown entry key", _entries(Y, '{ name = "p78", type = "float", unit = "pu" }'),
     r"entry 2 \('p78'\): unknown key unit"),
    ("name not allowed", _entries(Y, '{ name = "omega_G1", type = "float" }'),
     r"entry 2 \('omega_G1'\): 'omega_G1' is not a signal to_controller can carry; "
     r"allowed: p78, q78, sample, u_applied, v_dc, y"),
    ("duplicate", _entries(Y, '{ name = "p78", type = "float" }', '{ name = "y", type = "int" }'),
     r"entry 3 \('y'\): 'y' is already entry 1"),
    ("required missing", _entries('{ name = "p78", type = "float" }'),
     r"\[to_controller\]: missing required 'y'"),
    ("too many", _entries(*[Y] * 65), r"\[to_controller\]: 65 values, at most 64"),
    ("not TOML", "[to_controller\n", "is not valid TOML"),
]


@pytest.mark.parametrize(("text", "match"), [(t, m) for _, t, m in BAD_FILES],
                         ids=[case for case, _, _ in BAD_FILES])
def test_bad_files_name_the_file_and_the_place(tmp_path, text, match):
    path = write(tmp_path, text)
    with pytest.raises(LayoutError, match=match) as err:
        load(path)
    assert str(path) in str(err.value)


def test_to_plant_errors_name_their_table(tmp_path):
    path = write(tmp_path, '[to_controller]\nvalues = [' + Y + ']\n'
                 '[to_plant]\nvalues = [{ name = "y", type = "float" }]\n')
    with pytest.raises(LayoutError, match=r"\[to_plant\] entry 1 \('y'\): .* allowed: sample, u"):
        load(path)
    path = write(tmp_path, '[to_controller]\nvalues = [' + Y + ']\n'
                 '[to_plant]\nvalues = [{ name = "sample", type = "int" }]\n')
    with pytest.raises(LayoutError, match=r"\[to_plant\]: missing required 'u'"):
        load(path)


def test_unreadable_file_names_it(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(LayoutError, match=re.escape(f"cannot read UDP layout {path}")):
        load(path)


def test_a_side_that_skips_unknown_names_takes_any(tmp_path):
    from bridge.udp_link import PLANT_SIGNALS

    path = tmp_path / "layout.toml"
    path.write_text('[to_controller]\nvalues = [{ name = "y", type = "float" }, '
                    '{ name = "whatever_the_bench_sends", type = "int" }]\n'
                    '[to_plant]\nvalues = [{ name = "u", type = "float" }]\n')
    layout = load_layout(path, None, PLANT_SIGNALS)
    assert layout.to_controller.names == ("y", "whatever_the_bench_sends")
