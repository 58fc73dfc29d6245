#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Generate the C and Python code of the schema firmware/schema/tbm.toml (stdlib only).

    python3 tools/gen_schema.py                 # write every output (table OUTPUTS below)
    python3 tools/gen_schema.py --check         # exit 1 if a committed output is stale
    python3 tools/gen_schema.py --out-root DIR  # write the outputs under DIR instead (the staleness test)

Outputs (paths relative to the repository):
  firmware/include/tbm/tbm_schema.h  limits, enums (with their doc comments), flags, tbm_setting_t,
                                     the message functions' declarations
  firmware/src/tbm_schema.c          the message tables (tbm_err_str, ...) and the settings table
  firmware/src/tbm_abi.c             tbm_abi_sizeof, tbm_abi_limit and the field-by-field layout
                                     table of every struct a binding declares (tbm_abi_field)
  hil/src/tbmhil/_schema.py          (PY_OUT) the same for Python: enums, limits, flags, settings, and
                                     the ctypes declarations of the public structs, as data
  README.md, docs/protocol.md        the blocks between <!-- schema:NAME --> and <!-- /schema:NAME -->

The struct declarations are read from the public headers (tools/tbm_schema.py): the C table lists
offsetof/sizeof of every member by name, the Python module the members in header order, so a
binding that is out of date with the header fails its load-time check, member by member.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import tbm_schema
from tbm_schema import REPO, AbiStruct, Enum, Schema, Setting, c_double

# Where the generated Python module goes (one variable: the rig's package may move).
PY_OUT = Path("hil") / "src" / "tbmhil" / "_schema.py"
HEADER_OUT = Path("firmware") / "include" / "tbm" / "tbm_schema.h"
SOURCE_OUT = Path("firmware") / "src" / "tbm_schema.c"
ABI_OUT = Path("firmware") / "src" / "tbm_abi.c"
# Marked blocks of hand-written documents: (file, block name).
BLOCKS = ((Path("README.md"), "settings"), (Path("docs") / "protocol.md", "fault-codes"))

GENERATED = "Generated from firmware/schema/tbm.toml by tools/gen_schema.py: do not edit."
SPDX_C = "/* SPDX-License-Identifier: Apache-2.0 */"


def _cstr(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _doc_block(doc: str, indent: str = "") -> list[str]:
    lines = doc.strip().splitlines()
    if len(lines) == 1:
        return [f"{indent}/** {lines[0]} */"]
    return [f"{indent}/**"] + [f"{indent} * {ln}".rstrip() for ln in lines] + [f"{indent} */"]


def _enum_lines(c_type: str, doc: str, entries: list[tuple[str, str]]) -> list[str]:
    """typedef enum { NAME = 0, NAME, ... } c_type; with aligned member comments."""
    heads = [f"{name} = 0," if i == 0 else f"{name}," for i, (name, _) in enumerate(entries)]
    heads[-1] = heads[-1].rstrip(",")
    width = max(len(h) for h in heads) + 1
    out = _doc_block(doc) + ["typedef enum {"]
    for h, (_, d) in zip(heads, entries):
        out.append(f"    {h:<{width}}/**< {d} */" if d else f"    {h}")
    return out + [f"}} {c_type};", ""]


# ---- tbm_schema.h ------------------------------------------------------------------------------


def render_header(s: Schema) -> str:
    out = [
        SPDX_C,
        "/**",
        " * @file tbm_schema.h",
        " * @brief The schema of the library: limits, enums, flags, the settings table and the messages.",
        " *",
        f" * {GENERATED}",
        " * The schema is the one source of these names, values and texts (docs/controller.md, \"The",
        " * schema\"); the module headers include this file instead of defining them.",
        " */",
        "#ifndef TBM_SCHEMA_H",
        "#define TBM_SCHEMA_H",
        "",
        "#include <stddef.h>",
        "#include <stdint.h>",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        "/* ---- limits (the overridable maxima: override with -D; see tbm_config.h) ------------------ */",
        "",
    ]
    for lim in s.limits:
        out += _doc_block(lim.doc)
        if lim.overridable:
            out += [f"#ifndef {lim.name}", f"#define {lim.name} {lim.expr}", "#endif"]
        else:
            out.append(f"#define {lim.name} {lim.expr}")
    out += ["", "/* ---- enums ------------------------------------------------------------------------------ */", ""]
    for e in s.enums:
        entries = [(v.c, v.doc) for v in e.values]
        if e.count:
            entries.append((e.count, e.count_doc))
        out += _enum_lines(e.c, e.doc, entries)
    out += _enum_lines("tbm_abi_struct_t", "Structs whose size and members a binding can query (tbm_abi.h).",
                       [("TBM_ABI_" + a.id.upper(), f"{a.c}{' (opaque: size only)' if a.opaque else ''}")
                        for a in s.abi_structs] + [("TBM_ABI_STRUCT_COUNT_", "number of structs (not a struct)")])
    out += _enum_lines("tbm_abi_limit_t", "Compile-time values of this build (tbm_abi_limit).",
                       [(a.enum, a.doc or a.c) for a in s.abi_limits]
                       + [("TBM_ABI_LIMIT_COUNT_", "number of values (not a value)")])
    out += ["/* ---- flags ------------------------------------------------------------------------------ */", ""]
    for fs in s.flags:
        out += _doc_block(fs.doc)
        width = max(len(f"#define {f.c} 0x{f.value:X}u") for f in fs.values) + 1
        for f in fs.values:
            out.append(f"{f'#define {f.c} 0x{f.value:X}u':<{width}}/**< {f.doc} */")
        out.append("")
    out += [
        "/* ---- settings table (tbm_settings.h) ------------------------------------------------------ */",
        "",
        "/** Settings of tbm_agent_settings_t settable by name (tbm_schema_setting()). */",
        f"#define TBM_SETTING_COUNT {len(s.settings)}",
        "",
        "/** One setting of tbm_agent_settings_t: where it is, its range, its default and its text. */",
        "typedef struct {",
        "    const char *name;           /**< the field's name, e.g. \"horizon\" */",
        "    tbm_setting_type_t type;    /**< C type and rules of the value */",
        "    size_t offset;              /**< offsetof the field in tbm_agent_settings_t */",
        "    size_t count_offset;        /**< LIST: offsetof its entry count (an int field) */",
        "    int max_count;              /**< LIST: most entries (the field's array size) */",
        "    double min;                 /**< lower bound (LIST: of each entry) */",
        "    double max;                 /**< upper bound (LIST: of each entry); HUGE_VAL: none */",
        "    int min_open;               /**< 1: min itself is out of range */",
        "    int max_open;               /**< 1: max itself is out of range */",
        "    double bus_max;             /**< upper bound a bus node accepts (tbm_bus_init); max if the same */",
        "    double def;                 /**< default (not LIST) */",
        "    const int *def_list;        /**< LIST: the default entries */",
        "    int def_count;              /**< LIST: their number */",
        "    tbm_err_t error;            /**< tbm_agent_settings_check's verdict for a value out of range */",
        "} tbm_setting_t;",
        "",
        "/** The text of a setting for people (a separate table, so that an image that shows none links none). */",
        "typedef struct {",
        "    const char *unit;           /**< unit, \"\" if none */",
        "    const char *help;           /**< one line for --help */",
        "} tbm_setting_text_t;",
        "",
        "/** Setting `index` (0 .. TBM_SETTING_COUNT - 1) of the table, in the schema's order; NULL out of range. */",
        "const tbm_setting_t *tbm_schema_setting(int index);",
        "",
        "/** The unit and help of setting `index`; NULL out of range. */",
        "const tbm_setting_text_t *tbm_schema_setting_text(int index);",
        "",
        "/* ---- messages ----------------------------------------------------------------------------- */",
        "",
    ]
    for e in s.enums:
        if e.str_fn:
            out += _doc_block(e.str_doc)
            out += [f"const char *{e.str_fn}({e.c} {e.key});", ""]
    out += _doc_block("The CiA 301 EMCY error code of a fault code (the schema's emcy) and, in *error_register "
                      "(may be NULL), its error register; 0x1000 (generic error) and 0x01 for a code out of range.")
    out += ["uint16_t tbm_fault_emcy(tbm_fault_t fault, uint8_t *error_register);", ""]
    out += ["#ifdef __cplusplus", "}", "#endif", "", "#endif /* TBM_SCHEMA_H */", ""]
    return "\n".join(out)


# ---- tbm_schema.c ------------------------------------------------------------------------------


def _setting_entry(st: Setting) -> list[str]:
    off = f"offsetof(tbm_agent_settings_t, {st.name})"
    bus_max = st.bus_max.c() if st.bus_max else st.max.c()
    vals = [
        ("name", f"name_{st.name}"), ("type", "TBM_SETTING_" + st.type.upper()), ("offset", off),
        ("count_offset", f"offsetof(tbm_agent_settings_t, {st.count})" if st.type == "list" else "0u"),
        ("max_count", st.max_count if st.type == "list" else "0"), ("min", st.min.c()), ("max", st.max.c()),
        ("min_open", "1" if st.min_open else "0"), ("max_open", "1" if st.max_open else "0"), ("bus_max", bus_max),
        ("def", "0.0" if st.type == "list" else c_double(st.default)),  # type: ignore[arg-type]
        ("def_list", f"{st.name}_default" if st.type == "list" else "NULL"),
        ("def_count", str(len(st.default)) if isinstance(st.default, tuple) else "0"),
        ("error", st.error),
    ]
    return ["    {"] + [f"        .{k} = {v}," for k, v in vals] + ["    },"]


def _static_checks(s: Schema) -> list[str]:
    """#error when a build's maxima make a default invalid (the table would lie)."""
    out = []
    for st in s.settings:
        if isinstance(st.default, tuple):
            if st.max_count:
                out += [f"#if {st.max_count} < {len(st.default)}",
                        f'#error "the default of {st.name} has {len(st.default)} entries: {st.max_count} must be at '
                        f'least {len(st.default)}"', "#endif"]
            worst = max(st.default)
        else:
            worst = int(st.default) if float(st.default).is_integer() else 0
        if st.max.symbol and st.max.symbol not in ("inf", "INT_MAX") and worst:
            out += [f"#if {st.max.symbol} < {worst}",
                    f'#error "the default of {st.name} ({worst}) exceeds {st.max.symbol} of this build"', "#endif"]
    return out


def render_source(s: Schema) -> str:
    out = [
        SPDX_C,
        f"/* {GENERATED}",
        " * The message tables of the enums and the settings table (tbm_settings.h reads it). */",
        "#include <limits.h>",
        "#include <math.h>",
        "#include <stddef.h>",
        "",
        '#include "tbm/tbm_agent.h"',
        "",
        "/* Every text is an array of its own (a section of its own with -fdata-sections), so that an image",
        " * links only the texts it uses: a string literal would share one section with all the others. */",
        "",
    ]
    for e in s.enums:
        if not e.str_fn:
            continue
        out += [f"static const char msg_{e.key}_{i}[] = {_cstr(v.msg)};" for i, v in enumerate(e.values)]
        out += [f"static const char msg_{e.key}_unknown[] = {_cstr(e.unknown)};",
                f"static const char *const {e.key}_msg[{e.count}] = {{"]
        out += [f"    msg_{e.key}_{i}," for i in range(len(e.values))]
        out += ["};", "",
                f"const char *{e.str_fn}({e.c} {e.key})", "{",
                f"    if ((unsigned){e.key} >= (unsigned){e.count}) {{",
                f"        return msg_{e.key}_unknown;", "    }",
                f"    return {e.key}_msg[{e.key}];", "}", ""]
    fault = s.enum("fault")
    if any(v.emcy < 0 or not 0 <= v.emcy <= 0xFFFF or not 0 <= v.emcy_reg <= 0xFF for v in fault.values):
        raise SystemExit("gen_schema: every fault code needs emcy (0..0xFFFF) and emcy_reg (0..0xFF)")
    out += ["/* CiA 301 EMCY error code and error register of each fault code (the schema's emcy, emcy_reg). */",
            f"static const uint16_t fault_emcy[{fault.count}] = {{"]
    out += [f"    0x{v.emcy:04X}u,  /* {v.name} */" for v in fault.values]
    out += ["};", f"static const uint8_t fault_emcy_reg[{fault.count}] = {{"]
    out += [f"    0x{v.emcy_reg:02X}u,  /* {v.name} */" for v in fault.values]
    out += ["};", "",
            "uint16_t tbm_fault_emcy(tbm_fault_t fault, uint8_t *error_register)", "{",
            f"    const int ok = (unsigned)fault < (unsigned){fault.count};",
            "    if (error_register != NULL) {",
            "        *error_register = ok ? fault_emcy_reg[fault] : (uint8_t)0x01u;",
            "    }",
            "    return ok ? fault_emcy[fault] : (uint16_t)0x1000u;", "}", ""]
    for st in s.settings:
        out += [f"static const char name_{st.name}[] = {_cstr(st.name)};",
                f"static const char unit_{st.name}[] = {_cstr(st.unit)};",
                f"static const char help_{st.name}[] = {_cstr(st.help)};"]
    for st in s.settings:
        if isinstance(st.default, tuple):
            out.append(f"static const int {st.name}_default[] = {{{', '.join(str(x) for x in st.default)}}};")
    out += [""] + _static_checks(s) + ["", "static const tbm_setting_t settings[TBM_SETTING_COUNT] = {"]
    for st in s.settings:
        out += _setting_entry(st)
    out += ["};", "", "static const tbm_setting_text_t setting_text[TBM_SETTING_COUNT] = {"]
    out += [f"    {{unit_{st.name}, help_{st.name}}}," for st in s.settings]
    out += ["};", "",
            "const tbm_setting_t *tbm_schema_setting(int index)", "{",
            "    if (index < 0 || index >= TBM_SETTING_COUNT) {", "        return NULL;", "    }",
            "    return &settings[index];", "}", "",
            "const tbm_setting_text_t *tbm_schema_setting_text(int index)", "{",
            "    if (index < 0 || index >= TBM_SETTING_COUNT) {", "        return NULL;", "    }",
            "    return &setting_text[index];", "}", ""]
    return "\n".join(out)


# ---- tbm_abi.c ---------------------------------------------------------------------------------


def render_abi(s: Schema) -> str:
    out = [
        SPDX_C,
        f"/* {GENERATED}",
        " * Sizes, limits and the member layout of the public structs, so that a binding can check its",
        " * declarations member by member (tbm_abi.h). */",
        "#include <stddef.h>",
        "",
        '#include "tbm/tbm.h"',
        "",
        "size_t tbm_abi_sizeof(tbm_abi_struct_t which)",
        "{",
        "    switch (which) {",
    ]
    out += [f"    case TBM_ABI_{a.id.upper()}: return sizeof({a.c});" for a in s.abi_structs]
    out += ["    case TBM_ABI_STRUCT_COUNT_:", "    default: return 0;", "    }", "}", "",
            "long tbm_abi_limit(tbm_abi_limit_t which)", "{", "    switch (which) {"]
    out += [f"    case {a.enum}: return {a.c};" for a in s.abi_limits]
    out += ["    case TBM_ABI_LIMIT_COUNT_:", "    default: return -1;", "    }", "}", "",
            "typedef struct {", "    const char *name;", "    size_t offset;", "    size_t size;", "} abi_field_t;", "",
            "/* sizeof a member without an object: the operand of sizeof is not evaluated */",
            "#define ABI_FIELD(T, f) {#f, offsetof(T, f), sizeof(((T *)0)->f)}", ""]
    for a in s.abi_structs:
        if a.opaque:
            continue
        out.append(f"static const abi_field_t {a.id}_fields[] = {{")
        out += [f"    ABI_FIELD({a.c}, {f.name})," for f in a.fields]
        out += ["};", ""]
    out += ["static const struct {", "    const abi_field_t *fields;", "    int count;",
            "} abi_fields[TBM_ABI_STRUCT_COUNT_] = {"]
    for a in s.abi_structs:
        out.append("    {NULL, 0}," if a.opaque else
                   f"    {{{a.id}_fields, (int)(sizeof({a.id}_fields) / sizeof({a.id}_fields[0]))}},")
    out += ["};", "",
            "int tbm_abi_field_count(tbm_abi_struct_t which)", "{",
            "    if ((unsigned)which >= (unsigned)TBM_ABI_STRUCT_COUNT_) {", "        return 0;", "    }",
            "    return abi_fields[which].count;", "}", "",
            "tbm_err_t tbm_abi_field(tbm_abi_struct_t which, int index, const char **name, size_t *offset, size_t *size)",
            "{",
            "    const abi_field_t *f;",
            "    if (name == NULL || offset == NULL || size == NULL) {", "        return TBM_ERR_NULL;", "    }",
            "    if (index < 0 || index >= tbm_abi_field_count(which)) {", "        return TBM_ERR_SIZE;", "    }",
            "    f = &abi_fields[which].fields[index];",
            "    *name = f->name;", "    *offset = f->offset;", "    *size = f->size;", "    return TBM_OK;", "}", ""]
    return "\n".join(out)


# ---- _schema.py --------------------------------------------------------------------------------


def _py_dim(expr: str, s: Schema) -> str:
    macros = {a.c: a.id for a in s.abi_limits if re.fullmatch(r"[A-Za-z_]\w*", a.c)}
    return re.sub(r"0[xX][0-9a-fA-F]+|\d+|[A-Za-z_]\w*",
                  lambda m: m.group(0) if m.group(0)[0].isdigit() else f'L["{macros[m.group(0)]}"]', expr)


def _py_bound(b: tbm_schema.Bound) -> str:
    if b.symbol == "inf":
        return 'float("inf")'
    return repr(float(b.value))


def abi_fixed(s: Schema) -> dict[str, int]:
    """ABI limits whose value the schema fixes (not the overridable maxima): constant -> value."""
    fixed = {lim.name: lim.value for lim in s.limits if not lim.overridable}
    fixed.update({e.count: len(e.values) for e in s.enums if e.count})
    fixed["TBM_SETTING_COUNT"] = len(s.settings)
    return {a.id: fixed[a.c.removeprefix("(long)")] for a in s.abi_limits if a.c.removeprefix("(long)") in fixed}


def render_python(s: Schema) -> str:
    out = [
        "# SPDX-License-Identifier: Apache-2.0",
        '"""The schema of the controller for the rig.',
        "",
        GENERATED,
        "",
        "Enums (names in the C order; a value's Python name is its C name without the prefix, in lower",
        "case), limits, flags, the controller settings and the ctypes declarations of the public",
        "structs (as data: tbmhil.native builds and checks them). The overridable maxima (MAX_*_DEFAULT)",
        "are the defaults of a build: take a loaded build's from the library (tbm_abi_limit).",
        '"""',
        "",
        "from __future__ import annotations",
        "",
        "from dataclasses import dataclass",
        "from typing import Callable, Mapping",
        "",
        "Dim = Callable[[Mapping[str, int]], int]",
        "",
        "",
        "@dataclass(frozen=True)",
        "class Setting:",
        '    """One controller setting (tbm_setting_t): name, type, default, range, unit and help."""',
        "",
        "    name: str",
        "    type: str                  # int, double, bool, list",
        "    default: float | tuple[int, ...]",
        "    min: float",
        "    max: float                 # inf: none",
        "    min_open: bool",
        "    max_open: bool",
        "    bus_max: float             # what a bus node accepts (<= max)",
        "    max_limit: str             # the ABI limit max is (a build's value: tbm_abi_limit), or \"\"",
        "    unit: str",
        "    help: str",
        "    range: str                 # the range for people, with the default limits",
        "",
        "",
        "@dataclass(frozen=True)",
        "class Field:",
        '    """A struct member: kind (int, double, real, uint8, uint16, uint32, uint64, long, enum, pointer, opaque,',
        '    struct), the member struct\'s ABI id (kind struct) and the array sizes (outermost first)."""',
        "",
        "    name: str",
        "    kind: str",
        "    struct: str",
        "    dims: tuple[Dim, ...]",
        "",
        "",
        "@dataclass(frozen=True)",
        "class Struct:",
        '    """A public struct: its C name, the binding\'s class name, opaque (storage only) or its members."""',
        "",
        "    c: str",
        "    py: str",
        "    opaque: bool",
        "    fields: tuple[Field, ...]",
        "",
        "",
        "# ---- enums (C order) ----",
    ]
    for e in s.enums:
        out.append(f"# {e.c}")
        out.append(f"{e.key.upper()}_NAMES: tuple[str, ...] = (")
        out += [f"    {v.py!r}," for v in e.values]
        out.append(")")
    out += ["", "# CiA 301 EMCY (error code, error register) of each fault code, in the C order",
            "FAULT_EMCY: tuple[tuple[int, int], ...] = ("]
    out += [f"    (0x{v.emcy:04X}, 0x{v.emcy_reg:02X}),  # {v.name}" for v in s.enum("fault").values]
    out.append(")")
    out += ["", "# ---- limits (the overridable maxima: defaults) ----"]
    for lim in s.limits:
        name = lim.name.removeprefix("TBM_") + ("_DEFAULT" if lim.overridable else "")
        out.append(f"{name} = {lim.value}")
    out += ["", "# ---- flags ----"]
    for fs in s.flags:
        for f in fs.values:
            out.append(f"{f.c.removeprefix('TBM_')} = 0x{f.value:X}")
    out += ["", "# ---- ABI (tbm_abi_struct_t, tbm_abi_limit_t order) ----",
            "ABI_STRUCTS: tuple[str, ...] = (", *[f"    {a.id!r}," for a in s.abi_structs], ")",
            "ABI_LIMITS: tuple[str, ...] = (", *[f"    {a.id!r}," for a in s.abi_limits], ")",
            "", "# ---- controller settings (tbm_schema_setting order) ----", "SETTINGS: tuple[Setting, ...] = ("]
    macros = {a.c: a.id for a in s.abi_limits}
    for st in s.settings:
        default = repr(st.default) if isinstance(st.default, tuple) else repr(float(st.default))
        bus = st.bus_max or st.max
        out += [f"    Setting({st.name!r}, {st.type!r}, default={default},",
                f"            min={_py_bound(st.min)}, max={_py_bound(st.max)}, min_open={st.min_open}, "
                f"max_open={st.max_open}, bus_max={_py_bound(bus)}, max_limit={macros.get(st.max.symbol, '')!r},",
                f"            unit={st.unit!r}, range={st.range_text()!r},",
                f"            help={st.help!r}),"]
    out += [")", "",
            "# ---- what a build must agree on: the fixed limits and the enum counts (tbm_abi_limit) ----",
            "ABI_FIXED: dict[str, int] = {"]
    out += [f"    {k!r}: {v}," for k, v in abi_fixed(s).items()]
    out += ["}", "",
            "# ---- STATUS page signals of the DBC -> tbm_status_t members (\"rejects.<rx class>\") ----",
            "STATUS_SIGNALS: dict[str, str] = {"]
    out += [f"    {d['signal']!r}: {d['field']!r}," for d in s.proto.get("status", [])]
    out += ["}", "", "# ---- the public structs, from their header definitions ----", "STRUCTS: dict[str, Struct] = {"]
    for a in s.abi_structs:
        out.append(f"    {a.id!r}: Struct({a.c!r}, {a.py!r}, {a.opaque}, (")
        for f in a.fields:
            dims = "".join(f"lambda L: {_py_dim(d, s)}, " for d in f.dims)
            out.append(f"        Field({f.name!r}, {f.kind!r}, {f.struct!r}, ({dims.rstrip(', ')}{',' if f.dims else ''})),")
        out.append("    )),")
    out += ["}", ""]
    return "\n".join(out)


# ---- marked blocks -----------------------------------------------------------------------------


def _settings_block(s: Schema) -> str:
    rows = ["| setting | type | default | range | unit | meaning |", "|---|---|---|---|---|---|"]
    for st in s.settings:
        default = ",".join(str(x) for x in st.default) if isinstance(st.default, tuple) else (
            str(int(st.default)) if st.type != "double" else f"{st.default:g}")
        rng = st.range_text()
        if st.max.symbol and st.max.symbol not in ("inf", "INT_MAX"):
            rng += f" ({st.max.symbol})"
        if st.bus_max:
            rng += f"; on the bus ≤ {int(st.bus_max.value)} ({st.bus_max.symbol})"
        rows.append(f"| `{st.name}` | {st.type} | {default} | {rng} | {st.unit} | {st.help} |")
    return "\n".join(rows)


def _fault_block(s: Schema) -> str:
    e = s.enum("fault")
    rows = ["| code | name | meaning | CANopen EMCY code, error register |", "|---|---|---|---|"]
    rows += [f"| {i} | `{v.name}` | {v.msg} | 0x{v.emcy:04X}, 0x{v.emcy_reg:02X} |" for i, v in enumerate(e.values)]
    return "\n".join(rows)


def render_block(s: Schema, name: str) -> str:
    return {"settings": _settings_block, "fault-codes": _fault_block}[name](s)


def replace_block(text: str, name: str, body: str, path: Path) -> str:
    begin = f"<!-- schema:{name} (generated by tools/gen_schema.py from firmware/schema/tbm.toml) -->"
    end = f"<!-- /schema:{name} -->"
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise tbm_schema.SchemaError(f"{path}: no block `{begin}` ... `{end}`")
    return text[: i + len(begin)] + "\n" + body + "\n" + text[j:]


# ---- main --------------------------------------------------------------------------------------


def outputs(s: Schema, root: Path) -> dict[Path, str]:
    """Every generated file's relative path and its content (documents: the whole updated text)."""
    out = {HEADER_OUT: render_header(s), SOURCE_OUT: render_source(s), ABI_OUT: render_abi(s),
           PY_OUT: render_python(s)}
    for rel, name in BLOCKS:
        doc = out.get(rel) or (root / rel).read_text(encoding="utf-8")
        out[rel] = replace_block(doc, name, render_block(s, name), rel)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--schema", type=Path, default=tbm_schema.SCHEMA_PATH, help="the schema (default: %(default)s)")
    ap.add_argument("--include", type=Path, default=tbm_schema.INCLUDE_DIR,
                    help="the public headers (default: %(default)s)")
    ap.add_argument("--out-root", type=Path, default=REPO, help="write under this root (default: the repository)")
    ap.add_argument("--check", action="store_true", help="compare with the files under --out-root; exit 1 if stale")
    args = ap.parse_args(argv)
    try:
        s = tbm_schema.load(args.schema, args.include)
        files = outputs(s, REPO)
    except tbm_schema.SchemaError as e:
        print(f"gen_schema: {e}", file=sys.stderr)
        return 2
    if args.check:
        stale = [str(rel) for rel, text in files.items()
                 if not (args.out_root / rel).exists() or (args.out_root / rel).read_text(encoding="utf-8") != text]
        if stale:
            print(f"stale generated files: {', '.join(stale)}; run tools/gen_schema.py", file=sys.stderr)
            return 1
        print(f"gen_schema: {len(files)} generated files are up to date")
        return 0
    for rel, text in files.items():
        path = args.out_root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
