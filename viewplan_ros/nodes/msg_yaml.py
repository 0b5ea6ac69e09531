"""Dict/YAML -> ROS messages without rosidl_runtime_py (it is not on the pip ROS install).

``fill_message`` does what ``rosidl_runtime_py.set_message_fields`` does for ``ros2 topic pub``
and ``ros2 service call``, so the files in msg_examples/ can be checked and sent from Python
with the very data a user would type on the command line.
"""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import yaml
from rosidl_parser.definition import (
    AbstractGenericString, AbstractNestedType, AbstractSequence, Array, BasicType,
    NamespacedType,
)

#: Keys every msg_examples/*.yaml file has.
EXAMPLE_KEYS = ("interface", "target", "kind", "description", "command", "data")

_FLOAT_TYPES = {"float", "double", "long double"}
_FLOAT32_MAX = 3.4028234663852886e38
#: (min, max) of each integer type of the IDL, checked here so the error names the field.
_INT_RANGES = {
    "octet": (0, 2**8 - 1), "uint8": (0, 2**8 - 1), "int8": (-2**7, 2**7 - 1),
    "uint16": (0, 2**16 - 1), "int16": (-2**15, 2**15 - 1), "short": (-2**15, 2**15 - 1),
    "unsigned short": (0, 2**16 - 1), "uint32": (0, 2**32 - 1), "int32": (-2**31, 2**31 - 1),
    "long": (-2**31, 2**31 - 1), "unsigned long": (0, 2**32 - 1), "uint64": (0, 2**64 - 1),
    "int64": (-2**63, 2**63 - 1), "long long": (-2**63, 2**63 - 1),
    "unsigned long long": (0, 2**64 - 1),
}


class _BadValue(ValueError):
    """A value of the wrong shape; ``_fill`` adds the field and message type to the text."""


def type_name(msg_or_cls: Any) -> str:
    """``pkg/msg/Name`` (``pkg/srv/Name_Request`` for requests) of a message, for errors."""
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    parts = cls.__module__.split(".")
    return "/".join(parts[:2] + [cls.__name__]) if len(parts) >= 2 else cls.__name__


def _is_message(value: Any) -> bool:
    return hasattr(type(value), "get_fields_and_field_types") and hasattr(value, "SLOT_TYPES")


def _message_class(slot_type: NamespacedType) -> type:
    module = importlib.import_module(".".join(slot_type.namespaces))
    return getattr(module, slot_type.name)


def _scalar(slot_type: BasicType, value: Any) -> Any:
    """Coerce YAML scalars as the ROS CLI does: 1 is a valid float64, true is no number."""
    typename = slot_type.typename
    if typename in _FLOAT_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _BadValue(f"expected a number for {typename}, got {value!r}")
        if typename == "float" and abs(value) > _FLOAT32_MAX and abs(value) != float("inf"):
            raise _BadValue(f"{value} is out of range of float32")
        return float(value)
    if typename == "octet" and isinstance(value, (bytes, bytearray)) and len(value) == 1:
        return bytes(value)
    if typename == "char" and isinstance(value, int) and not isinstance(value, bool):
        return chr(value) if 0 <= value < 128 else value  # the setter reports the rest
    if typename in _INT_RANGES:
        low, high = _INT_RANGES[typename]
        if isinstance(value, bool) or not isinstance(value, int):
            raise _BadValue(f"expected an integer for {typename}, got {value!r}")
        if not low <= value <= high:
            raise _BadValue(f"{value} is out of range [{low}, {high}] of {typename}")
        return bytes([value]) if typename == "octet" else value
    if typename == "boolean":
        if not isinstance(value, bool):
            raise _BadValue(f"expected true/false, got {value!r}")
        return value
    return value


def _convert(slot_type: Any, value: Any, current: Any, where: str) -> Any:
    """Value to assign to one field, built from its rosidl type and the YAML value."""
    if isinstance(slot_type, NamespacedType):
        if isinstance(value, dict):
            return _fill(current if _is_message(current) else _message_class(slot_type)(),
                         value, where)
        if _is_message(value):
            return value
        raise _BadValue(f"expected a mapping for {'/'.join(slot_type.namespaced_name())}, "
                        f"got {value!r}")
    if isinstance(slot_type, AbstractNestedType):
        element = slot_type.value_type
        if isinstance(value, (bytes, bytearray)) and isinstance(element, BasicType) and (
                element.typename == "uint8"):
            value = list(value)
        if not isinstance(value, (list, tuple)):
            raise _BadValue(f"expected a list, got {value!r}")
        if isinstance(slot_type, Array) and len(value) != slot_type.size:
            raise _BadValue(f"expected exactly {slot_type.size} items, got {len(value)}")
        if isinstance(slot_type, AbstractSequence) and slot_type.has_maximum_size() and (
                len(value) > slot_type.maximum_size):
            raise _BadValue(f"at most {slot_type.maximum_size} items, got {len(value)}")
        items = []
        for i, item in enumerate(value):
            try:
                items.append(_convert(element, item, None, f"{where}[{i}]"))
            except _BadValue as exc:
                raise _BadValue(f"item {i}: {exc}") from exc
        return items
    if isinstance(slot_type, BasicType):
        return _scalar(slot_type, value)
    if isinstance(slot_type, AbstractGenericString):
        if not isinstance(value, str):
            raise _BadValue(f"expected a string, got {value!r}")
        if slot_type.has_maximum_size() and len(value) > slot_type.maximum_size:
            raise _BadValue(f"at most {slot_type.maximum_size} characters, got {len(value)}")
        return value
    return value


def _fill(msg: Any, values: dict, where: str) -> Any:
    # Jazzy's generated setters check types only with ROS_PYTHON_CHECK_FIELDS=1, so the checks
    # above are what turns a wrong value into an error here rather than at serialisation.
    fields = msg.get_fields_and_field_types()
    slot_types = dict(zip(fields, msg.SLOT_TYPES))
    for name, value in values.items():
        path = f"{where}.{name}" if where else name
        if name not in slot_types:
            raise ValueError(f"unknown field {name!r} (at {path!r}) for message type "
                             f"{type_name(msg)}; its fields are: {', '.join(fields) or 'none'}")
        try:
            setattr(msg, name, _convert(slot_types[name], value, getattr(msg, name), path))
        except (_BadValue, AssertionError, TypeError) as exc:
            raise ValueError(f"bad value for field {path!r} ({fields[name]}) of message type "
                             f"{type_name(msg)}: {exc}") from exc
    return msg


def fill_message(msg: Any, values: dict | None) -> Any:
    """Set the fields of ``msg`` from a (nested) dict in place and return it.

    Unknown field names and values of the wrong shape raise ValueError naming the field and
    the message type, so a typo in an example file is an error, not a silently empty field.
    """
    if values is None:
        return msg
    if not isinstance(values, dict):
        raise ValueError(f"values for {type_name(msg)} must be a mapping, got {values!r}")
    return _fill(msg, values, "")


def resolve_interface(interface: str) -> type:
    """Class for ``pkg/msg/Name``; the Request class for ``pkg/srv/Name`` (what a user sends)."""
    parts = interface.strip().split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv") or not all(parts):
        raise ValueError(f"interface {interface!r} is not of the form pkg/msg/Name or "
                         "pkg/srv/Name")
    package, kind, name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError as exc:
        raise ValueError(f"interface {interface!r}: cannot import {package}.{kind} ({exc})"
                         ) from exc
    cls = getattr(module, name, None)
    if cls is None:
        raise ValueError(f"interface {interface!r}: {package}.{kind} has no {name}")
    return cls.Request if kind == "srv" else cls


def load_example(path: str | Path) -> tuple[str, Any]:
    """(interface, filled message or service request) of one msg_examples/*.yaml file."""
    path = Path(path)
    spec = yaml.safe_load(path.read_text())
    if not isinstance(spec, dict):
        raise ValueError(f"{path}: expected a mapping with keys {', '.join(EXAMPLE_KEYS)}")
    missing = [key for key in EXAMPLE_KEYS if key not in spec]
    if missing:
        raise ValueError(f"{path}: missing key(s) {missing}")
    interface = str(spec["interface"])
    try:
        msg = fill_message(resolve_interface(interface)(), spec["data"])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    return interface, msg
