"""Parameter tables of the rospy nodes for docs/ros_api.md, from their Config dataclasses.

``python3 -m segue.ros.api_doc sim|semantic_mapper|explorer`` prints a Markdown table of every
parameter of that node, nested configs flattened into ``a/b/c`` names, with type, default, unit
(from the name's suffix) and the field's ``#:`` comment. The defaults come from the dataclasses
(the only defaults), so the tables cannot drift from the code; test_ros_api_doc.py checks that
docs/ros_api.md lists every parameter.
"""
from __future__ import annotations

import dataclasses
import inspect
import re
import sys
import types
import typing

_UNITS = (("_radps", "rad/s"), ("_mps2", "m/s^2"), ("_radps2", "rad/s^2"), ("_mps", "m/s"),
          ("_rad", "rad"), ("_deg", "deg"), ("_hz", "Hz"), ("_px", "px"), ("_s", "s"),
          ("_m", "m"))


def unit_of(name: str) -> str:
    """The unit a field name states by its suffix (``max_range_m`` -> m), or ""."""
    for suffix, unit in sorted(_UNITS, key=lambda s: -len(s[0])):
        if name.endswith(suffix):
            return unit
    return ""


def field_comments(cls: type) -> dict[str, str]:
    """``#:`` comments of a dataclass's fields (on the line, or on the lines just above)."""
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    out: dict[str, str] = {}
    pending: list[str] = []
    open_field = ""  # a field whose inline comment continues on the next "#:" line
    for line in src.splitlines():
        s = line.strip()
        if s.startswith("#:"):
            text = s[2:].strip()
            if open_field:
                out[open_field] += " " + text
                if out[open_field].count("(") <= out[open_field].count(")"):
                    open_field = ""
            else:
                pending.append(text)
            continue
        open_field = ""
        m = re.match(r"(\w+)\s*:\s*[^=]+(=.*)?$", s)
        if m and not s.startswith(("def ", "class ", "return", "@")):
            name = m.group(1)
            inline = re.search(r"#:\s*(.*)$", s)
            text = " ".join(pending + ([inline.group(1)] if inline else []))
            if text:
                out[name] = text
            if inline and text.count("(") > text.count(")"):
                open_field = name
        pending = []
    return out


def _type_name(t) -> str:
    if t in (int, float, bool, str):
        return {int: "int", float: "double", bool: "bool", str: "string"}[t]
    origin = typing.get_origin(t)
    if origin is tuple:
        args = typing.get_args(t)
        return f"{_type_name(args[0]) if args else 'any'}[]"
    if origin is typing.Union or origin is getattr(types, "UnionType", typing.Union):  # 3.10+
        members = [a for a in typing.get_args(t) if a is not type(None)]
        return " or ".join(_type_name(a) for a in members) + " or null"
    if t is dict or origin is dict:
        return "mapping"
    return getattr(t, "__name__", str(t))


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'`"{v}"`' if v == "" else f"`{v}`"
    if isinstance(v, tuple):
        if len(v) and isinstance(v[0], tuple):
            return "(see code)"
        return "`[" + ", ".join(str(x) for x in v) + "]`"
    if isinstance(v, dict):
        return "`{}`" if not v else "(mapping)"
    if v is None:
        return "null"
    if isinstance(v, float):
        return f"`{v:g}`"
    return f"`{v}`"


def rows(cls: type, prefix: str = "", default=None) -> list[tuple[str, str, str, str, str]]:
    """(name, type, default, unit, meaning) of every parameter of ``cls``, nested flattened.
    The defaults are those in effect: a nested config's values are read from its parent's
    default (a default_factory may differ from the nested class's own defaults)."""
    hints = typing.get_type_hints(cls)
    comments = field_comments(cls)
    default = cls() if default is None else default
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        hint = hints.get(f.name)
        name = f"{prefix}{f.name}"
        value = getattr(default, f.name)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            out += rows(hint, name + "/", value)
            continue
        out.append((name, _type_name(hint), _fmt(value), unit_of(f.name),
                    comments.get(f.name, "")))
    return out


def table(cls: type, prefix: str = "") -> str:
    lines = ["| name | type | default | unit | meaning |", "| --- | --- | --- | --- | --- |"]
    for r in rows(cls, prefix):
        lines.append("| `" + r[0] + "` | " + " | ".join(x.replace("|", "\\|") for x in r[1:])
                     + " |")
    return "\n".join(lines)


def node_configs() -> dict[str, type]:
    """The Config dataclass of each rospy node."""
    from segue.ros.explorer_node import ExplorerNodeConfig
    from segue.ros.semantic_mapper_node import SemanticMapperNodeConfig
    from segue.ros.sim_node import SimNodeConfig

    return {"sim": SimNodeConfig, "semantic_mapper": SemanticMapperNodeConfig,
            "explorer": ExplorerNodeConfig}


README_BEGIN = "<!-- node parameters: generated from docs/ros_api.md by " \
    "`python3 -m segue.ros.api_doc --readme`; do not edit -->"
README_END = "<!-- end of node parameters -->"


def readme_parameter_block(ros_api_md: str) -> str:
    """The README's node parameter section: each node's ``### Parameters`` table of
    docs/ros_api.md in a collapsed ``<details>`` block, between the README markers."""
    out = [README_BEGIN, ""]
    node = ""
    lines = ros_api_md.split("\n")
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("## "):
            node = line[3:].strip()
        if line.startswith("### Parameters") and node:
            j = i + 1
            while j < len(lines) and not lines[j].startswith("|"):
                j += 1
            k = j
            while k < len(lines) and lines[k].startswith("|"):
                k += 1
            out += [f"<details><summary><code>{node}</code>: {k - j - 2} parameters</summary>",
                    "", *lines[j:k], "", "</details>", ""]
            i = k
            continue
        i += 1
    out.append(README_END)
    return "\n".join(out)


def update_readme(readme_path, ros_api_path) -> bool:
    """Rewrite the README's parameter block from docs/ros_api.md; True if it changed."""
    from pathlib import Path

    readme = Path(readme_path).read_text()
    a, b = readme.index(README_BEGIN), readme.index(README_END) + len(README_END)
    new = readme[:a] + readme_parameter_block(Path(ros_api_path).read_text()) + readme[b:]
    if new != readme:
        Path(readme_path).write_text(new)
    return new != readme


if __name__ == "__main__":
    if sys.argv[1:] == ["--readme"]:
        from pathlib import Path

        root = Path(__file__).resolve().parents[2]
        changed = update_readme(root / "README.md", root / "docs" / "ros_api.md")
        print("README.md updated" if changed else "README.md already up to date")
        raise SystemExit(0)
    configs = node_configs()
    for name in sys.argv[1:] or list(configs):
        print(f"### {name}\n")
        print(table(configs[name]))
        print()
