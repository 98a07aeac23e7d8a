"""The shipped sample configs name every key the config readers know.

The list of keys is not written here: daemon.config.schema_keys() reads a config with every table
present while the readers record what they ask for, so a key added to a reader and forgotten in
the samples fails this test. Keys may appear commented out (`# lr = 1e-4`): the sample then
documents the default without setting it."""

from __future__ import annotations

import re
from pathlib import Path

from daemon.config import load_config, schema_keys

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "systemd" / "vegbot.toml.example"
HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.]+)\s*\]\]?")
ASSIGN = re.compile(r"^\s*([A-Za-z0-9_]+)\s*=(.*)$")
INLINE_KEY = re.compile(r"([A-Za-z0-9_]+)\s*=")


def named_keys(text: str) -> set[str]:
    """Dotted names of the tables and keys a TOML sample sets or shows commented out."""
    names: set[str] = set()
    section = ""
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("#"):
            line = line.lstrip("#").strip()
        m = HEADER.match(line)
        if m:
            section = m.group(2) + ("[]" if m.group(1) == "[[" else "")
            parts = section.split(".")
            names.update(".".join(parts[: i + 1]) for i in range(len(parts)))
            continue
        m = ASSIGN.match(line)
        if not m:
            continue
        key = f"{section}.{m.group(1)}" if section else m.group(1)
        names.add(key)
        value = m.group(2).split("#", 1)[0]
        for inline in re.findall(r"\{([^}]*)\}", value):  # lanes = [{ coil = 16, ... }]
            names.update(f"{key}[].{k}" for k in INLINE_KEY.findall(inline))
    return {n.replace("[][]", "[]") for n in names}


def readme_sample() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## Configuration", 1)[1]
    return section.split("```toml", 1)[1].split("```", 1)[0]


def test_schema_comes_from_the_readers() -> None:
    keys = schema_keys()
    # One from each reader, including firmware_io's [io] table and its lane tables.
    for k in ("belt.speed_cm_s", "cameras.anterior.roi", "learn.global_pool", "io.keepalive_ms",
              "io.lanes[].coil"):
        assert k in keys
    assert len(keys) > 80


def test_the_extractor_reads_commented_and_inline_keys() -> None:
    sample = '[io]\n# timeout_ms = 50\nlanes = [{ coil = 16, name = "left" }]  # x = 1\n'
    assert named_keys(sample) == {"io", "io.timeout_ms", "io.lanes", "io.lanes[].coil",
                                  "io.lanes[].name"}


def test_unit_example_names_every_key() -> None:
    missing = sorted(schema_keys() - named_keys(EXAMPLE.read_text(encoding="utf-8")))
    assert not missing, f"{EXAMPLE.name} does not name: {', '.join(missing)}"


def test_unit_example_loads_as_shipped() -> None:
    cfg = load_config(EXAMPLE)
    assert cfg.io is not None and cfg.cameras.anterior.source.startswith("/dev/")


def test_readme_sample_names_every_key() -> None:
    missing = sorted(schema_keys() - named_keys(readme_sample()))
    assert not missing, f"README's sample config does not name: {', '.join(missing)}"


def test_no_sample_names_a_key_the_readers_do_not_know() -> None:
    for name, text in (("example", EXAMPLE.read_text(encoding="utf-8")),
                       ("README", readme_sample())):
        unknown = sorted(named_keys(text) - schema_keys())
        assert not unknown, f"{name} names unknown keys: {unknown}"


def test_the_shared_reader_sits_below_both_packages() -> None:
    """daemon imports firmware_io; so neither firmware_io nor checkedtoml may import daemon."""
    import ast

    offenders = []
    for pkg in ("firmware_io", "checkedtoml"):
        for path in (REPO / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                    [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
                offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] == "daemon"]
    assert offenders == []
