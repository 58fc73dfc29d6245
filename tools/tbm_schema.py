# SPDX-License-Identifier: Apache-2.0
"""Read the schema firmware/schema/tbm.toml and the structs of the public headers (stdlib only).

Shared by tools/gen_schema.py (C header, C tables, Python module) and tools/gen_dbc.py (the
DBC). Every consistency rule that does not need a compiler is checked here, so that a bad schema
fails at generation with a message, not later in a build:

* enum values, limits, flags and settings are unique; every symbol a range or a default names is
  a limit or INT_MAX / inf; defaults lie within their ranges;
* the settings are exactly the fields of tbm_agent_settings_t that are not structural (each with
  the C type its setting type needs), so that a new field cannot be forgotten;
* the structs a binding declares are parsed from their header definitions (the header stays the
  documentation of a struct), every member type is known and every array size is built from
  ABI limits, so that the binding can size it from the loaded build.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
SCHEMA_PATH = REPO / "firmware" / "schema" / "tbm.toml"
INCLUDE_DIR = REPO / "firmware" / "include" / "tbm"

INT_MAX = 2**31 - 1
INF = float("inf")
SETTING_TYPES = ("int", "double", "bool", "list")


class SchemaError(ValueError):
    """The schema (or a header it refers to) is inconsistent."""


@dataclass(frozen=True)
class EnumValue:
    name: str        # e.g. BAD_CRC
    c: str           # TBM_RX_BAD_CRC
    py: str          # bad_crc
    doc: str
    msg: str
    emcy: int = -1      # fault codes: the CiA 301 EMCY error code (-1: none)
    emcy_reg: int = 0   # and its error register


@dataclass(frozen=True)
class Enum:
    key: str
    c: str
    prefix: str
    doc: str
    values: tuple[EnumValue, ...]
    count: str = ""          # the count sentinel (TBM_RX_CLASS_COUNT_), "" if none
    count_doc: str = ""
    str_fn: str = ""         # the message function (tbm_rx_class_str), "" if none
    str_doc: str = ""
    unknown: str = ""        # its text for a value out of range

    @property
    def count_limit(self) -> str:
        """The ABI limit id of the count (TBM_RX_CLASS_COUNT_ -> rx_class_count)."""
        return self.count.removeprefix("TBM_").rstrip("_").lower()


@dataclass(frozen=True)
class Limit:
    name: str
    expr: str           # the C definition (a number or another limit)
    value: int          # resolved default
    overridable: bool
    doc: str


@dataclass(frozen=True)
class Flag:
    c: str
    py: str
    value: int
    doc: str


@dataclass(frozen=True)
class FlagSet:
    prefix: str
    doc: str
    values: tuple[Flag, ...]


@dataclass(frozen=True)
class Bound:
    """A range bound: a number, or a symbol (limit, INT_MAX, inf) with its default value."""

    symbol: str         # "" for a plain number
    value: float

    def c(self) -> str:
        if self.symbol == "inf":
            return "HUGE_VAL"
        if self.symbol:
            return f"(double){self.symbol}"
        return c_double(self.value)


@dataclass(frozen=True)
class Setting:
    name: str
    type: str
    default: float | tuple[int, ...]
    min: Bound
    max: Bound
    min_open: bool
    max_open: bool
    bus_max: Bound | None
    count: str           # list: the count field
    max_count: str       # list: the limit bounding the count
    unit: str
    error: str           # TBM_ERR_...
    help: str

    def range_text(self) -> str:
        """The range for people, with the defaults of the limits (e.g. 1..1000, >= 0, (0, 1))."""
        lo, hi = _num(self.min.value), _num(self.max.value)
        if self.max.symbol == "inf" or self.max.symbol == "INT_MAX":
            return f"> {lo}" if self.min_open else f">= {lo}"
        if self.min_open or self.max_open:
            return f"{'(' if self.min_open else '['}{lo}, {hi}{')' if self.max_open else ']'}"
        return f"{lo}..{hi}"


@dataclass(frozen=True)
class Field:
    name: str
    kind: str                 # int double real uint8 uint16 uint32 long enum pointer opaque struct
    struct: str = ""          # kind struct: the member's abi id
    dims: tuple[str, ...] = ()   # C array sizes, outermost first


@dataclass(frozen=True)
class AbiStruct:
    id: str
    c: str
    py: str
    opaque: bool
    header: str
    fields: tuple[Field, ...]


@dataclass(frozen=True)
class AbiLimit:
    id: str
    c: str
    doc: str

    @property
    def enum(self) -> str:
        return "TBM_ABI_" + self.id.upper()


@dataclass
class Schema:
    limits: list[Limit]
    enums: list[Enum]
    flags: list[FlagSet]
    settings: list[Setting]
    settings_struct: str
    structural: list[str]
    abi_structs: list[AbiStruct]
    abi_limits: list[AbiLimit]
    proto: dict[str, Any]
    limit_values: dict[str, int] = field(default_factory=dict)

    def enum(self, key: str) -> Enum:
        for e in self.enums:
            if e.key == key:
                return e
        raise SchemaError(f"no enum {key!r}")

    def limit(self, name: str) -> int:
        return self.limit_values[name]


def c_double(x: float) -> str:
    """A C double literal that reads back exactly."""
    r = repr(float(x))
    return r if any(ch in r for ch in ".en") else r + ".0"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def number(v: Any, where: str) -> float:
    """A number of the schema: int, float or a fraction "a/b" (exact: 1/65535)."""
    if isinstance(v, bool):
        raise SchemaError(f"{where}: expected a number, got {v!r}")
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str) and re.fullmatch(r"\d+/\d+", v):
        return float(Fraction(v))
    raise SchemaError(f"{where}: expected a number, got {v!r}")


def _need(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise SchemaError(f"{where}: missing {key!r}")
    return d[key]


def _unique(names: list[str], what: str) -> None:
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise SchemaError(f"duplicate {what} {n!r}")
        seen.add(n)


# ---- the TOML --------------------------------------------------------------------------------


def _limits(raw: list[dict[str, Any]]) -> tuple[list[Limit], dict[str, int]]:
    out: list[Limit] = []
    values: dict[str, int] = {}
    for d in raw:
        name = _need(d, "name", "limit")
        v = _need(d, "value", name)
        if isinstance(v, str):
            if v not in values:
                raise SchemaError(f"limit {name}: {v!r} is not a limit defined before it")
            value, expr = values[v], v
        elif isinstance(v, int) and not isinstance(v, bool):
            value = v
            expr = (f"0x{v:X}" if d.get("hex", False) else str(v)) + d.get("suffix", "")
        else:
            raise SchemaError(f"limit {name}: value must be an integer or a limit")
        out.append(Limit(name, expr, value, bool(d.get("overridable", False)), _need(d, "doc", name)))
        values[name] = value
    _unique([l.name for l in out], "limit")
    values["INT_MAX"] = INT_MAX
    return out, values


#: CiA 301 data types of the CiA 402 PDO signals: (bits, signed, EDS DataType index)
CIA402_TYPES: dict[str, tuple[int, bool, int]] = {
    "INTEGER8": (8, True, 0x0002), "INTEGER16": (16, True, 0x0003), "INTEGER32": (32, True, 0x0004),
    "UNSIGNED8": (8, False, 0x0005), "UNSIGNED16": (16, False, 0x0006), "UNSIGNED32": (32, False, 0x0007),
}
CIA402_PDO_MAX_BYTES = 8   # a PDO is one classic CAN frame


def _cia402_limits(raw: list[dict[str, Any]], values: dict[str, int]) -> list[Limit]:
    """The limits of the CiA 402 PDO layouts ([[proto.cia402]]; the schema file says which), checked:
    known types, signals within the frame and not overlapping, unique names."""
    out: list[Limit] = []

    def add(name: str, v: int, doc: str, hexa: bool = False, suffix: str = "u") -> None:
        if name in values:
            raise SchemaError(f"proto.cia402: limit {name} is defined twice")
        out.append(Limit(name, (f"0x{v:X}" if hexa else str(v)) + suffix, v, False, doc))
        values[name] = v

    for d in raw:
        pdo, cob = _need(d, "pdo", "proto.cia402"), _need(d, "cob", "proto.cia402")
        base = _need(d, "base", pdo)
        if not isinstance(base, int) or not 0 <= base <= 0x780 or base & 0x7F:
            raise SchemaError(f"proto.cia402 {pdo}: base {base!r} is not a CiA 301 function code (multiple of 0x80)")
        add(f"TBM_CIA402_{cob}_BASE", base, f"CiA 301 predefined connection set: {cob} COB-ID base (+ node-ID).",
            hexa=True)
        used: set[int] = set()
        end = 0
        for sg in _need(d, "signal", pdo):
            name = _need(sg, "name", pdo)
            typ = _need(sg, "type", name)
            if typ not in CIA402_TYPES:
                raise SchemaError(f"proto.cia402 {pdo}.{name}: unknown type {typ!r} ({', '.join(CIA402_TYPES)})")
            byte, nbytes = int(_need(sg, "byte", name)), CIA402_TYPES[typ][0] // 8
            span = set(range(byte, byte + nbytes))
            if byte < 0 or byte + nbytes > CIA402_PDO_MAX_BYTES or span & used:
                raise SchemaError(f"proto.cia402 {pdo}.{name}: bytes {byte}..{byte + nbytes - 1} overlap another "
                                  f"signal or leave the {CIA402_PDO_MAX_BYTES}-byte frame")
            used |= span
            end = max(end, byte + nbytes)
            obj = int(_need(sg, "object", name))
            add(f"TBM_CIA402_{pdo}_{_need(sg, 'macro', name)}_BYTE", byte,
                f"{pdo} byte of {name} 0x{obj:04X} ({typ}, little endian).")
            if "per_unit" in sg:
                add(f"TBM_CIA402_{pdo}_{sg['macro']}_PER_UNIT", int(sg["per_unit"]),
                    f"Units of {name} 0x{obj:04X} per {sg.get('unit', '1')}.", suffix="")
            for v in sg.get("values", []):
                add(_need(v, "c", name), int(_need(v, "value", name)), f"{name} 0x{obj:04X}: {_need(v, 'name', name)}.",
                    suffix="")
        add(f"TBM_CIA402_{pdo}_LEN", end, f"{cob} payload length, bytes (the end of its last signal).")
    return out


def _enums(raw: list[dict[str, Any]]) -> list[Enum]:
    out = []
    for d in raw:
        key = _need(d, "key", "enum")
        prefix = _need(d, "prefix", key)
        vals = []
        for v in _need(d, "values", key):
            name = _need(v, "name", key)
            msg = v.get("msg", "")
            doc = v.get("doc", msg)
            if not doc:
                raise SchemaError(f"enum {key}: value {name} needs doc or msg")
            vals.append(EnumValue(name, v.get("c", prefix + name), name.lower(), doc, msg,
                                  int(v.get("emcy", -1)), int(v.get("emcy_reg", 0))))
        e = Enum(key=key, c=_need(d, "c", key), prefix=prefix, doc=_need(d, "doc", key), values=tuple(vals),
                 count=d.get("count", ""), count_doc=d.get("count_doc", ""), str_fn=d.get("str", ""),
                 str_doc=d.get("str_doc", ""), unknown=d.get("unknown", ""))
        if e.str_fn and (not e.count or not e.unknown or any(not v.msg for v in e.values)):
            raise SchemaError(f"enum {key}: a message function needs a count, `unknown` and a msg per value")
        _unique([v.c for v in vals], f"value of enum {key}")
        out.append(e)
    _unique([e.key for e in out], "enum key")
    _unique([e.c for e in out], "enum type")
    return out


def _flags(raw: list[dict[str, Any]]) -> list[FlagSet]:
    out = []
    for d in raw:
        prefix = _need(d, "prefix", "flags")
        vals = tuple(Flag(prefix + _need(v, "name", prefix), _need(v, "name", prefix).lower(),
                          int(_need(v, "value", prefix)), _need(v, "doc", prefix)) for v in _need(d, "values", prefix))
        for f in vals:
            if f.value <= 0 or f.value & (f.value - 1):
                raise SchemaError(f"flag {f.c}: a flag is one bit, got {f.value:#x}")
        if len({f.value for f in vals}) != len(vals):
            raise SchemaError(f"flags {prefix}*: two flags share a bit")
        out.append(FlagSet(prefix, _need(d, "doc", prefix), vals))
    return out


def _bound(v: Any, where: str, limits: dict[str, int]) -> Bound:
    if isinstance(v, str) and v == "inf":
        return Bound("inf", INF)
    if isinstance(v, str) and v in limits:
        return Bound(v, float(limits[v]))
    return Bound("", number(v, where))


def _settings(raw: list[dict[str, Any]], limits: dict[str, int], errors: Enum) -> list[Setting]:
    out = []
    err_names = {v.name: v.c for v in errors.values}
    for d in raw:
        name = _need(d, "name", "setting")
        t = _need(d, "type", name)
        if t not in SETTING_TYPES:
            raise SchemaError(f"setting {name}: type {t!r} is not one of {', '.join(SETTING_TYPES)}")
        lo, hi = _bound(_need(d, "min", name), f"{name}.min", limits), _bound(_need(d, "max", name), f"{name}.max", limits)
        if lo.symbol == "inf" or lo.value > hi.value:
            raise SchemaError(f"setting {name}: empty range")
        if t != "double" and (hi.symbol == "inf" or not lo.value.is_integer() or not hi.value.is_integer()):
            raise SchemaError(f"setting {name}: an integer setting needs integer bounds (INT_MAX for none)")
        if t == "bool" and (lo.value, hi.value) != (0.0, 1.0):
            raise SchemaError(f"setting {name}: a bool is 0..1")
        bus_max = _bound(d["bus_max"], f"{name}.bus_max", limits) if "bus_max" in d else None
        err = _need(d, "error", name)
        if err not in err_names:
            raise SchemaError(f"setting {name}: error {err!r} is not a tbm_err_t value")
        raw_default = _need(d, "default", name)
        s = Setting(name=name, type=t, default=(tuple(int(x) for x in raw_default) if t == "list"
                                               else number(raw_default, f"{name}.default")),
                    min=lo, max=hi, min_open=bool(d.get("min_open", False)), max_open=bool(d.get("max_open", False)),
                    bus_max=bus_max, count=d.get("count", ""), max_count=d.get("max_count", ""),
                    unit=_need(d, "unit", name), error=err_names[err], help=_need(d, "help", name))
        if t == "list":
            if not s.count or s.max_count not in limits:
                raise SchemaError(f"setting {name}: a list needs `count` (its count field) and `max_count` (a limit)")
            if not 1 <= len(s.default) <= limits[s.max_count]:   # type: ignore[arg-type]
                raise SchemaError(f"setting {name}: the default has {len(s.default)} entries")  # type: ignore[arg-type]
        for x in (s.default if isinstance(s.default, tuple) else (s.default,)):
            if not _in_range(s, float(x)):
                raise SchemaError(f"setting {name}: the default {x!r} is outside its range {s.range_text()}")
        out.append(s)
    _unique([s.name for s in out], "setting")
    return out


def _in_range(s: Setting, x: float) -> bool:
    lo_ok = x > s.min.value if s.min_open else x >= s.min.value
    hi_ok = x < s.max.value if s.max_open else x <= s.max.value
    return lo_ok and hi_ok and (s.type == "double" or float(x).is_integer())


def load(path: Path = SCHEMA_PATH, include_dir: Path = INCLUDE_DIR) -> Schema:
    """The schema, checked, with the parsed struct declarations of include_dir's headers."""
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    limits, values = _limits(raw.get("limit", []))
    limits += _cia402_limits(raw.get("proto", {}).get("cia402", []), values)
    enums = _enums(raw.get("enum", []))
    err = next((e for e in enums if e.c == "tbm_err_t"), None)
    if err is None:
        raise SchemaError("the schema must define tbm_err_t")
    settings = _settings(raw.get("setting", []), values, err)
    sec = raw.get("settings", {})
    abi_limits = [AbiLimit(_need(d, "id", "abi_limit"), _need(d, "c", "abi_limit"), d.get("doc", ""))
                  for d in raw.get("abi_limit", [])]
    abi_limits += [AbiLimit(e.count_limit, e.count, f"values of {e.c}") for e in enums if e.count]
    _unique([a.id for a in abi_limits], "abi limit")
    schema = Schema(limits=limits, enums=enums, flags=_flags(raw.get("flags", [])), settings=settings,
                    settings_struct=_need(sec, "struct", "settings"), structural=list(sec.get("structural", [])),
                    abi_structs=[], abi_limits=abi_limits, proto=raw.get("proto", {}), limit_values=values)
    schema.abi_structs = _abi_structs(raw.get("abi_struct", []), schema, include_dir)
    _check_settings_struct(schema)
    return schema


# ---- the headers' structs ----------------------------------------------------------------------

_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_BASIC = {"int": "int", "double": "double", "tbm_real_t": "real", "uint8_t": "uint8", "unsigned char": "uint8",
          "uint16_t": "uint16", "uint32_t": "uint32", "uint64_t": "uint64", "long": "long", "int16_t": "int16", "int32_t": "int32"}
_DECL = re.compile(r"^(?P<type>(?:const\s+)?(?:unsigned\s+char|[A-Za-z_]\w*))\s*(?P<ptr>\*?)\s*"
                   r"(?P<name>[A-Za-z_]\w*)\s*(?P<dims>(?:\[[^\]]+\]\s*)*)$")
_IDENT = re.compile(r"[A-Za-z_]\w*")
_TOKEN = re.compile(r"0[xX][0-9a-fA-F]+|\d+|[A-Za-z_]\w*")


def headers(include_dir: Path = INCLUDE_DIR) -> dict[str, str]:
    """The public headers' text without comments, by file name."""
    return {p.name: _COMMENT.sub(" ", p.read_text(encoding="utf-8")) for p in sorted(include_dir.glob("*.h"))}


def struct_body(texts: dict[str, str], c_name: str) -> tuple[str, str, str]:
    """(header, "struct" | "union", body) of `typedef struct|union { body } c_name;`."""
    end_re = re.compile(r"\}\s*" + re.escape(c_name) + r"\s*;")
    for header, text in texts.items():
        m = end_re.search(text)
        if not m:
            continue
        depth, i = 0, m.start()
        while i >= 0:
            if text[i] == "}":
                depth += 1
            elif text[i] == "{":
                depth -= 1
                if depth == 0:
                    break
            i -= 1
        head = re.search(r"typedef\s+(struct|union)\s*$", text[:i])
        if i < 0 or not head:
            raise SchemaError(f"{header}: {c_name} is not `typedef struct|union {{ ... }} {c_name};`")
        return header, head.group(1), text[i + 1:m.start()]
    raise SchemaError(f"no definition of {c_name} in the public headers")


def _split_decls(body: str) -> list[str]:
    out, depth, start = [], 0, 0
    for i, ch in enumerate(body):
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        elif ch == ";" and depth == 0:
            out.append(" ".join(body[start:i].split()))
            start = i + 1
    if body[start:].strip():
        raise SchemaError(f"unterminated declaration {body[start:].strip()!r}")
    return [d for d in out if d]


def _dim(expr: str, macros: dict[str, str], where: str) -> str:
    expr = " ".join(expr.split())
    if not re.fullmatch(r"[\w\s+*()]+", expr):
        raise SchemaError(f"{where}: array size [{expr}] may only add and multiply")
    for ident in _TOKEN.findall(expr):
        if not re.fullmatch(r"0[xX][0-9a-fA-F]+|\d+", ident) and ident not in macros:
            raise SchemaError(f"{where}: array size [{expr}] uses {ident}, which is not an ABI limit (tbm.toml abi_limit)")
    return expr


def parse_fields(texts: dict[str, str], c_name: str, schema: Schema, declared: dict[str, str]) -> tuple[str, list[Field]]:
    """The members of struct c_name, in declaration order; `declared` maps C struct types to ABI ids."""
    header, kind, body = struct_body(texts, c_name)
    if kind != "struct":
        raise SchemaError(f"{c_name} is a union: declare it opaque")
    enums = {e.c for e in schema.enums} | {"tbm_abi_struct_t", "tbm_abi_limit_t"}
    macros = {a.c: a.id for a in schema.abi_limits if _IDENT.fullmatch(a.c)}
    fields: list[Field] = []
    for decl in _split_decls(body):
        where = f"{header}: {c_name}"
        u = re.fullmatch(r"union\s*\{.*\}\s*(?P<name>\w+)", decl, re.S)
        if u:
            fields.append(Field(u["name"], "opaque"))
            continue
        m = _DECL.match(decl)
        if not m or "," in decl:
            raise SchemaError(f"{where}: cannot read the member `{decl}` (one plain declarator per line)")
        ctype = " ".join(m["type"].split())
        dims = tuple(_dim(d, macros, f"{where}.{m['name']}") for d in re.findall(r"\[([^\]]+)\]", m["dims"]))
        if m["ptr"]:
            fk, sid = "pointer", ""
        elif ctype in _BASIC:
            fk, sid = _BASIC[ctype], ""
        elif ctype in enums:
            fk, sid = "enum", ""
        elif ctype in declared:
            fk, sid = "struct", declared[ctype]
        else:
            raise SchemaError(f"{where}.{m['name']}: member type {ctype!r} is neither a basic type, an enum of the "
                              f"schema nor a struct declared before {c_name} (tbm.toml abi_struct)")
        fields.append(Field(m["name"], fk, sid, dims))
    _unique([f.name for f in fields], f"member of {c_name}")
    return header, fields


def _abi_structs(raw: list[dict[str, Any]], schema: Schema, include_dir: Path) -> list[AbiStruct]:
    texts = headers(include_dir)
    declared: dict[str, str] = {}
    out = []
    for d in raw:
        sid, c, py = _need(d, "id", "abi_struct"), _need(d, "c", "abi_struct"), _need(d, "py", "abi_struct")
        opaque = bool(d.get("opaque", False))
        if opaque:
            header = struct_body(texts, c)[0]
            fields: list[Field] = []
        else:
            header, fields = parse_fields(texts, c, schema, declared)
            declared[c] = sid
        out.append(AbiStruct(sid, c, py, opaque, header, tuple(fields)))
    _unique([a.id for a in out], "abi struct id")
    _unique([a.py for a in out], "abi struct py name")
    return out


def _check_settings_struct(schema: Schema) -> None:
    st = next((a for a in schema.abi_structs if a.c == schema.settings_struct), None)
    if st is None:
        raise SchemaError(f"{schema.settings_struct} must be an abi_struct (its fields are checked)")
    fields = {f.name: f for f in st.fields}
    covered = set(schema.structural)
    for s in schema.settings:
        f = fields.get(s.name)
        if f is None:
            raise SchemaError(f"setting {s.name}: {st.c} has no field {s.name}")
        want = "double" if s.type == "double" else "int"
        if f.kind != want or len(f.dims) != (1 if s.type == "list" else 0):
            raise SchemaError(f"setting {s.name}: a {s.type} setting needs a field `{want} {s.name}"
                              f"{'[...]' if s.type == 'list' else ''};` in {st.c}")
        covered.add(s.name)
        if s.type == "list":
            cf = fields.get(s.count)
            if cf is None or cf.kind != "int" or cf.dims:
                raise SchemaError(f"setting {s.name}: its count {s.count!r} must be an int field of {st.c}")
            covered.add(s.count)
    missing = [f for f in fields if f not in covered]
    if missing:
        raise SchemaError(f"{st.c}: field(s) {', '.join(missing)} are neither a setting nor structural "
                          "(firmware/schema/tbm.toml: add a [[setting]] or list them in settings.structural)")
    unknown = [f for f in schema.structural if f not in fields]
    if unknown:
        raise SchemaError(f"settings.structural names {', '.join(unknown)}, which {st.c} does not have")
