"""The ctypes mirror in wire.py equals the layout the Rust compiler chose (RUST_LAYOUT)."""

import ctypes

import pytest

from sim_host import wire

CLASSES = sorted(wire.RUST_LAYOUT)


def test_every_struct_of_the_mirror_is_in_the_rust_layout():
    structs = {
        n
        for n, v in vars(wire).items()
        if isinstance(v, type) and issubclass(v, ctypes.Structure) and v is not ctypes.Structure
    }
    assert structs == set(wire.RUST_LAYOUT)


@pytest.mark.parametrize("name", CLASSES)
def test_size_alignment_type_name(name):
    type_name, size, align, _ = wire.RUST_LAYOUT[name]
    cls = getattr(wire, name)
    assert ctypes.sizeof(cls) == size
    assert ctypes.alignment(cls) == align
    assert cls.type_name() == type_name
    assert type_name.startswith("dmpwalk.") and type_name.endswith(f".v{wire.SCHEMA_VERSION}")


@pytest.mark.parametrize("name", CLASSES)
def test_field_names_order_and_offsets(name):
    _, size, _, offsets = wire.RUST_LAYOUT[name]
    cls = getattr(wire, name)
    fields = [f[0] for f in cls._fields_]
    assert fields == list(offsets), "field names or order differ"
    for field, offset in offsets.items():
        assert getattr(cls, field).offset == offset, field
    # The fields tile the struct: no hidden padding that the Rust side would not have.
    end = max(getattr(cls, f).offset + getattr(cls, f).size for f in fields)
    assert end == size


def test_joint_names():
    assert len(wire.JOINT_NAMES) == wire.JOINT_COUNT == 12
    assert wire.JOINT_NAMES[:6] == tuple(
        "left_" + j
        for j in ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
    )
    assert wire.JOINT_NAMES[6:] == tuple(n.replace("left_", "right_") for n in wire.JOINT_NAMES[:6])
