import h5py

from flapcfd.io.provenance import FORMAT_VERSION, read_stamp, stamp


def test_stamp_round_trip(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        stamp(f, "flapcfd-test", {"case": "[case]\nname = 'x'\n"})
    with h5py.File(p, "r") as f:
        s = read_stamp(f)
    assert s["format"] == "flapcfd-test"
    assert s["format_version"] == FORMAT_VERSION
    assert s["creator"] == "flapcfd"
    assert s["input/case"] == "[case]\nname = 'x'\n"
