"""PX4's event metadata: every EVENT id the autopilot can send, with its text and argument types.

PX4 describes its events in a JSON metadata file that its build generates from the sources
(``Tools/px_process_events.py`` → ``build/…/events/all_events.json``) and that a vehicle serves
to ground stations as component information over MAVLink FTP; QGroundControl reads it to show
each EVENT's text. Beeline ships a reduced copy (``data/px4_events.json``: id → name, message,
argument types; the enums the arguments use) made by :func:`reduce_metadata` from PX4 main
(March 2026), so that a companion with no FTP download still names every event — not only a
hand-kept few. ``python -m companion.mavlink.px4_event_catalog EVENTS.json [ENUMS.json …] OUT``
remakes it from a newer PX4 (the build's ``all_events.json`` already holds its enums).

Message syntax (libevents): ``{N}`` is the N-th argument (1-based, over all arguments, including
the ``modes`` and ``health_component_index`` that health and arming reports carry first);
``{N:.2}`` two decimals; a unit may follow (``{1:.1m/s}``, ``{2m_v}``: vertical metres); ``\\<``
escapes ``<``. Pure data and parsing: no I/O beyond reading the JSON.
"""

from __future__ import annotations

import json
import re
import struct
import sys
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

#: Sizes (struct codes, little-endian) of libevents' base argument types.
BASE_TYPES: dict[str, str] = {
    "uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I", "int32_t": "i",
    "uint64_t": "Q", "int64_t": "q", "float": "f",
}
#: Units as libevents writes them in a placeholder, and how they read.
UNITS = {"m": "m", "m_v": "m", "m/s": "m/s", "m/s_v": "m/s", "m^2": "m²", "s": "s", "%": "%", "deg": "°",
         "rad": "rad", "A": "A", "V": "V", "mAh": "mAh", "C": "°C", "Hz": "Hz"}

_PLACEHOLDER = re.compile(r"\{(\d+)(?::)?(?:\.(\d+))?([^}]*)\}")


@dataclass(frozen=True, slots=True)
class EnumSpec:
    """An argument enum: base type and entries (value → description); a bitfield joins its flags."""

    base: str
    entries: dict[int, str]
    bitfield: bool = False

    def describe(self, value: int) -> str:
        if not self.bitfield:
            return self.entries.get(value, str(value))
        parts = [d for bit, d in sorted(self.entries.items()) if bit and value & bit == bit]
        return ", ".join(parts) if parts else str(value)


@dataclass(frozen=True, slots=True)
class EventSpec:
    """One event: PX4's name, its message template and its argument types (libevents names)."""

    id: int
    name: str
    message: str
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class EventCatalog:
    """Events by id and the enums their arguments use."""

    events: dict[int, EventSpec]
    enums: dict[str, EnumSpec] = field(default_factory=dict)

    def get(self, event_id: int) -> EventSpec | None:
        return self.events.get(event_id)

    def by_name(self, name: str) -> EventSpec | None:
        for spec in self.events.values():
            if spec.name == name:
                return spec
        return None

    def _base(self, type_name: str) -> tuple[str, EnumSpec | None]:
        t = type_name.split("::")[-1]
        if t in BASE_TYPES:
            return BASE_TYPES[t], None
        enum = self.enums.get(t)
        if enum is None:
            raise KeyError(type_name)
        return BASE_TYPES[enum.base], enum

    def values(self, spec: EventSpec, arguments: bytes) -> list[str] | None:
        """The arguments as text (an enum by its description), None if they cannot be unpacked."""
        try:
            parts = [self._base(t) for t in spec.args]
        except KeyError:
            return None
        fmt = "<" + "".join(code for code, _ in parts)
        try:
            raw = struct.unpack_from(fmt, bytes(arguments).ljust(40, b"\0"))
        except struct.error:
            return None
        return [enum.describe(int(v)) if enum is not None else v for v, (_code, enum) in zip(raw, parts)]

    def text(self, event_id: int, arguments: bytes = b"") -> str:
        """The user text of an event with its arguments filled in, else "PX4 event 0x%08x"."""
        spec = self.events.get(event_id)
        if spec is None:
            return f"PX4 event 0x{event_id:08x}"
        message = spec.message.replace("\\<", "<").replace("\\>", ">")
        if "{" not in message:
            return message
        values = self.values(spec, arguments)

        def fill(m: re.Match[str]) -> str:
            i = int(m.group(1))
            if values is None or not 1 <= i <= len(values):
                return m.group(0)
            v = values[i - 1]
            unit = UNITS.get(m.group(3), m.group(3))
            if isinstance(v, float) and m.group(2) is not None:
                s = f"{v:.{int(m.group(2))}f}"
            elif isinstance(v, float):
                s = f"{v:g}"
            else:
                s = str(v)
            return f"{s} {unit}" if unit else s

        return _PLACEHOLDER.sub(fill, message)


def reduce_metadata(*documents: dict[str, Any]) -> dict[str, Any]:
    """The shipped catalog from PX4 metadata documents (events and enums: ``{"components": {id:
    {"namespace", "event_groups", "enums"}}}``): ``{"events": {id: [name, message, [types]]},
    "enums": {name: [base, bitfield, {value: description}]}}``. An event id is the component id
    (1 = PX4, 0 = common) in the top byte over the 24-bit id PX4 writes."""
    events: dict[str, list[Any]] = {}
    enums: dict[str, list[Any]] = {}
    for doc in documents:
        for cid, comp in doc.get("components", {}).items():
            for group in comp.get("event_groups", {}).values():
                for sub_id, ev in group.get("events", {}).items():
                    full = (int(cid) << 24) | (int(sub_id) & 0xFFFFFF)
                    events[str(full)] = [ev["name"], ev["message"], [a["type"] for a in ev.get("arguments", [])]]
            for name, en in comp.get("enums", {}).items():
                enums[name] = [en["type"], bool(en.get("is_bitfield")),
                               {str(k): e.get("description") or e.get("name", "") for k, e in en["entries"].items()}]
    return {"source": "PX4 event metadata (Tools/px_process_events.py, src/lib/events/enums.json)",
            "events": dict(sorted(events.items(), key=lambda kv: int(kv[0]))), "enums": dict(sorted(enums.items()))}


def dump(reduced: dict[str, Any]) -> str:
    """The reduced document as JSON, one event or enum a line (diffs stay readable)."""
    def block(items: dict[str, Any]) -> str:
        return ",\n".join(f"  {json.dumps(k)}: {json.dumps(v, ensure_ascii=False)}" for k, v in items.items())
    return (f'{{"source": {json.dumps(reduced["source"])},\n"events": {{\n{block(reduced["events"])}\n}},\n'
            f'"enums": {{\n{block(reduced["enums"])}\n}}}}\n')


def catalog_from(reduced: dict[str, Any]) -> EventCatalog:
    """An :class:`EventCatalog` from a reduced document (:func:`reduce_metadata`'s output)."""
    events = {int(k): EventSpec(int(k), v[0], v[1], tuple(v[2])) for k, v in reduced["events"].items()}
    enums = {k: EnumSpec(v[0], {int(x): d for x, d in v[2].items()}, bool(v[1])) for k, v in reduced["enums"].items()}
    return EventCatalog(events, enums)


@cache
def default_catalog() -> EventCatalog:
    """The catalog shipped with Beeline (read once; immutable)."""
    text = resources.files("companion.mavlink").joinpath("data/px4_events.json").read_text(encoding="utf-8")
    return catalog_from(json.loads(text))


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print("usage: python -m companion.mavlink.px4_event_catalog EVENTS.json [ENUMS.json ...] OUT.json",
              file=sys.stderr)
        return 2
    docs = [json.loads(Path(p).read_text(encoding="utf-8")) for p in argv[:-1]]
    Path(argv[-1]).write_text(dump(reduce_metadata(*docs)), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
