"""Bytes <-> messages (docs/ICD.md, "Payloads").

msgpack maps with string keys are the wire form. Goal and MapUpdate are also accepted as JSON
text so a person can type them: a payload whose first non-blank byte is ``{`` is JSON,
whatever its Zenoh encoding says. Every failure raises :class:`ProtocolError`.
"""

from __future__ import annotations

import json
from typing import Any, TypeVar

import msgpack

from protocol.errors import ProtocolError
from protocol.messages import Cancel, Goal, MapUpdate, Message, Resume

ENCODING = "application/msgpack"
MAX_PAYLOAD = 1 << 20  # [bytes] default input limit (1 MiB)
TYPED_BY_PEOPLE = (Goal, MapUpdate, Cancel, Resume)

M = TypeVar("M", bound=Message)


def encode(msg: Message) -> bytes:
    """The msgpack wire form of ``msg``."""
    return msgpack.packb(msg.to_dict(), use_bin_type=True)


class _NonFinite(float):
    """Stands for a JSON ``NaN`` / ``Infinity`` literal until its field is known."""

    literal: str

    def __new__(cls, literal: str) -> _NonFinite:
        x = super().__new__(cls, "nan")
        x.literal = literal
        return x


def _non_finite_path(obj: Any) -> tuple[str, str] | None:
    """Field path and literal of the first :class:`_NonFinite` in ``obj`` (iterative: any depth)."""
    stack: list[tuple[str, Any]] = [("", obj)]
    while stack:
        path, v = stack.pop()
        if isinstance(v, _NonFinite):
            return path, v.literal
        if isinstance(v, dict):
            stack.extend((f"{path}.{k}" if path else str(k), x) for k, x in reversed(v.items()))
        elif isinstance(v, list):
            stack.extend((f"{path}[{i}]", x) for i, x in reversed(list(enumerate(v))))
    return None


def _is_json(payload: bytes) -> bool:
    return payload.lstrip().startswith(b"{")


#: what a person could type, quoted in the messages of rejected Goal / MapUpdate payloads
EXAMPLES: dict[type[Message], str] = {Goal: '{"position": [9.0, 9.0]}', MapUpdate: '{"add": [[4.0, 5.0]]}',
                                     Cancel: '{}', Resume: '{}'}


def decode_dict(payload: bytes, *, allow_json: bool, max_bytes: int = MAX_PAYLOAD,
                example: str = EXAMPLES[Goal]) -> dict[str, Any]:
    """Parse ``payload`` into a dict without schema checks; ``example`` is quoted in errors."""
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"payload must be bytes, got {type(payload).__name__}")
    payload = bytes(payload)
    if len(payload) > max_bytes:
        raise ProtocolError(
            f"payload of {len(payload)} bytes exceeds the limit of {max_bytes} bytes; send less"
        )
    if not payload.strip():
        raise ProtocolError("empty payload: send a msgpack map or a JSON object")
    if allow_json and _is_json(payload):
        constants: list[str] = []

        def constant(name: str) -> float:
            constants.append(name)
            return _NonFinite(name)

        try:
            text = payload.decode("utf-8")
            obj = json.loads(text, parse_constant=constant)
        except UnicodeDecodeError as exc:
            raise ProtocolError(f"JSON payload is not UTF-8 text ({exc.reason})") from exc
        except json.JSONDecodeError as exc:
            raise ProtocolError(
                f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}; "
                f"send e.g. {example}"
            ) from exc
        except RecursionError as exc:
            raise ProtocolError(f"JSON nested too deeply; send a flat object such as {example}") from exc
        except ValueError as exc:  # e.g. an integer of more than 4300 digits
            raise ProtocolError(f"invalid JSON: {str(exc).split(';')[0]}; write numbers as plain "
                                "decimals such as 9.0") from exc
        if constants:
            where = _non_finite_path(obj)
            path, literal = where if where is not None else ("", constants[0])
            top = path.split("[", 1)[0].split(".", 1)[0] or None
            raise ProtocolError(
                f"field '{path}': JSON {literal} is not a number here; numbers must be finite, "
                "write a plain number such as 9.0" if path else
                f"JSON contains {literal}: numbers must be finite (write a plain number)",
                field=top)
    else:
        try:
            obj = msgpack.unpackb(
                payload, raw=False, strict_map_key=True,
            )
        except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError,
                TypeError, UnicodeDecodeError) as exc:
            why = str(exc).strip().rstrip(".") or type(exc).__name__
            if allow_json:
                raise ProtocolError(f"payload is not a valid msgpack map ({why}) nor JSON text "
                                    f"(a JSON object starts with '{{'); send e.g. {example}") from exc
            raise ProtocolError(f"payload is not a valid msgpack map ({why})") from exc
        except Exception as exc:  # msgpack raises a few other types on hostile input
            raise ProtocolError(f"payload is not valid msgpack: {type(exc).__name__}") from exc
    if not isinstance(obj, dict):
        raise ProtocolError(f"payload must be a map/object, got {type(obj).__name__}")
    if not all(isinstance(k, str) for k in obj):
        raise ProtocolError("payload map keys must be strings")
    return obj


def decode(cls: type[M], payload: bytes, *, now: float | None = None,
           max_bytes: int = MAX_PAYLOAD) -> M:
    """Decode and validate one ``cls`` message.

    For the messages people type (Goal, MapUpdate) JSON is accepted and a missing ``stamp``
    is filled with ``now`` [s] when given.
    """
    people = cls in TYPED_BY_PEOPLE
    d = decode_dict(payload, allow_json=people, max_bytes=max_bytes,
                    example=EXAMPLES.get(cls, EXAMPLES[Goal]))
    if people and "stamp" not in d and now is not None:
        d = {**d, "stamp": now}
    return cls.from_dict(d)
