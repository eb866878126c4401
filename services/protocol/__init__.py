"""The planner service's wire protocol: key expressions, versioned messages, JSON Schemas."""

from services.protocol.keys import Keys, check_robot_name
from services.protocol.messages import (
    PROTOCOL_VERSION,
    ErrorCode,
    Limits,
    PlanRequest,
    ProtocolError,
    TargetUpdate,
    decode,
    encode,
    error_message,
    plan_reply,
    plan_update,
)

__all__ = [
    "PROTOCOL_VERSION",
    "ErrorCode",
    "Keys",
    "Limits",
    "PlanRequest",
    "ProtocolError",
    "TargetUpdate",
    "check_robot_name",
    "decode",
    "encode",
    "error_message",
    "plan_reply",
    "plan_update",
]
