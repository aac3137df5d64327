"""The exceptions of ogr_rs: every one names what failed and where (file, line, field)."""

from __future__ import annotations


class OgrError(Exception):
    """Any failure of the OGR-rs library (an unknown scenario, a bad path, ...)."""

    def __init__(self, message: str, **fields):
        super().__init__(message)
        self.message = message
        for k, v in fields.items():
            setattr(self, k, v)

    def __reduce__(self):
        fields = {k: v for k, v in self.__dict__.items() if k != "message"}
        return (_rebuild, (type(self), self.message, fields))


def _rebuild(cls, message, fields):
    return cls(message, **fields)


class CompileError(OgrError):
    """A reward script that does not compile or has not the shape of a reward.

    Attributes: ``file`` (the script's origin), ``line`` and ``column`` (1-based, None
    where unknown), ``reason`` (the message alone) and ``rendered`` (the message with the
    offending line and a caret, as ``ogr reward check`` prints it).
    """

    file: str
    line: int | None
    column: int | None
    reason: str
    rendered: str


class EvalError(OgrError):
    """A failed evaluation: ``kind`` is the sandbox's class (``budget``, ``timeout``,
    ``non-finite``, ``arithmetic``, ...), with ``component``, ``file``, ``line``,
    ``column``, and ``row`` in a batch."""

    kind: str
    component: str | None
    file: str
    line: int | None
    column: int | None
    row: int | None


class ObservationError(OgrError, ValueError):
    """Observation values a reward cannot be evaluated on: ``problems`` lists every one
    (an unknown variable, a wrong type, a value out of range, a needed variable missing),
    ``field`` names the variable of the first, ``row`` the batch row."""

    problems: list
    field: str | None
    row: int | None


class RegistryError(OgrError):
    """An invalid observation registry: ``problems`` holds every problem (``file``,
    ``line``, ``variable``, ``field``, ``message``); ``file``, ``line`` and ``field`` are
    the first one's."""

    problems: list
    file: str
    line: int
    field: str
