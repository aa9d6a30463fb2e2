"""runlab's protobuf messages for MCAP episode logs, built at import time from a descriptor.

Building the descriptor in Python means no protoc step (and no grpcio-tools); ``runlab_sim.proto``
beside this file is the readable copy, and a test checks that the two declare the same fields.
"""

from __future__ import annotations

from pathlib import Path

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf import timestamp_pb2 as _timestamp_pb2  # puts timestamp.proto in the pool
from google.protobuf.message import Message

PACKAGE = "runlab.sim"
FILE_NAME = "runlab/sim/proto/runlab_sim.proto"
PROTO_PATH = Path(__file__).with_name("runlab_sim.proto")

# message -> fields as (type, name, number[, oneof]); types are written as in the .proto file.
MESSAGES: dict[str, list[tuple]] = {
    "MetaValue": [
        ("string", "text", 1, "kind"),
        ("int64", "integer", 2, "kind"),
        ("double", "real", 3, "kind"),
        ("bool", "flag", 4, "kind"),
    ],
    "EpisodeInfo": [
        ("string", "name", 1),
        ("double", "fps", 2),
        ("repeated string", "joint_names", 3),
        ("map<string, MetaValue>", "meta", 4),
        ("bool", "fell", 5),
        ("uint32", "length", 6),
        ("uint32", "actor_obs_dim", 7),
        ("uint32", "critic_obs_dim", 8),
        ("repeated string", "reward_terms", 9),
    ],
    "JointState": [
        ("google.protobuf.Timestamp", "timestamp", 1),
        ("repeated string", "name", 2),
        ("repeated double", "position", 3),
        ("repeated double", "velocity", 4),
        ("repeated double", "effort", 5),
        ("repeated double", "base_velocity", 6),
    ],
    "PlanarVelocity": [("double", "vx", 1), ("double", "vy", 2), ("double", "wz", 3)],
    "PolicyStep": [
        ("google.protobuf.Timestamp", "timestamp", 1),
        ("uint32", "step", 2),
        ("double", "time", 3),
        ("PlanarVelocity", "command", 4),
        ("PlanarVelocity", "velocity", 5),
        ("repeated double", "actor_obs", 6),
        ("repeated double", "critic_obs", 7),
        ("repeated double", "action", 8),
        ("repeated double", "joint_target", 9),
        ("repeated double", "q_ref", 10),
        ("repeated double", "qd_ref", 11),
        ("double", "reward", 12),
        ("map<string, double>", "reward_terms", 13),
        ("bool", "done", 14),
    ],
}

_F = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    "double": _F.TYPE_DOUBLE,
    "string": _F.TYPE_STRING,
    "bool": _F.TYPE_BOOL,
    "uint32": _F.TYPE_UINT32,
    "int64": _F.TYPE_INT64,
}


def _add_field(
    msg: descriptor_pb2.DescriptorProto, type_: str, name: str, number: int, oneof: int | None
) -> None:
    repeated = type_.startswith("repeated ")
    type_ = type_.removeprefix("repeated ")
    field = msg.field.add(name=name, number=number)
    field.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
    if oneof is not None:
        field.oneof_index = oneof
    if type_ in _SCALARS:
        field.type = _SCALARS[type_]
        return
    field.type = _F.TYPE_MESSAGE
    if type_.startswith("map<"):  # protoc's encoding: a nested FooEntry {key = 1; value = 2}
        key, value = (t.strip() for t in type_[4:-1].split(","))
        entry = msg.nested_type.add(name="".join(p.title() for p in name.split("_")) + "Entry")
        entry.options.map_entry = True
        _add_field(entry, key, "key", 1, None)
        _add_field(entry, value, "value", 2, None)
        field.label = _F.LABEL_REPEATED
        field.type_name = f".{PACKAGE}.{msg.name}.{entry.name}"
    else:
        field.type_name = "." + (type_ if "." in type_ else f"{PACKAGE}.{type_}")


def file_descriptor_proto() -> descriptor_pb2.FileDescriptorProto:
    """The schema as a ``FileDescriptorProto`` (what MCAP files embed, with its dependencies)."""
    fdp = descriptor_pb2.FileDescriptorProto(name=FILE_NAME, package=PACKAGE, syntax="proto3")
    fdp.dependency.append(_timestamp_pb2.DESCRIPTOR.name)
    for msg_name, fields in MESSAGES.items():
        msg = fdp.message_type.add(name=msg_name)
        oneofs: dict[str, int] = {}
        for type_, name, number, *oneof in fields:
            index = None
            if oneof:
                if oneof[0] not in oneofs:
                    oneofs[oneof[0]] = len(msg.oneof_decl)
                    msg.oneof_decl.add(name=oneof[0])
                index = oneofs[oneof[0]]
            _add_field(msg, type_, name, number, index)
    return fdp


def _build() -> dict[str, type[Message]]:
    pool = descriptor_pool.Default()
    try:
        file = pool.FindFileByName(FILE_NAME)
    except KeyError:
        file = pool.Add(file_descriptor_proto())
    return {
        name: message_factory.GetMessageClass(d) for name, d in file.message_types_by_name.items()
    }


_CLASSES = _build()
MetaValue = _CLASSES["MetaValue"]
EpisodeInfo = _CLASSES["EpisodeInfo"]
JointState = _CLASSES["JointState"]
PlanarVelocity = _CLASSES["PlanarVelocity"]
PolicyStep = _CLASSES["PolicyStep"]

__all__ = [
    "PROTO_PATH",
    "EpisodeInfo",
    "JointState",
    "MetaValue",
    "PlanarVelocity",
    "PolicyStep",
    "file_descriptor_proto",
]
