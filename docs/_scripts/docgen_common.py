"""Shared helpers of the docs generator: paths, Markdown tables, docstring parsing."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
REPO = DOCS.parent
OUT = DOCS / "_generated"


def _write(path: Path, text: str) -> None:
    """Write ``text`` only if it changed (keeps Sphinx's incremental builds incremental)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _table(header: list[str], rows: list[list[str]], align: str | None = None) -> str:
    align = align or "|" + "|".join("---" for _ in header) + "|"
    lines = ["| " + " | ".join(header) + " |", align]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _attribute_docs(doc: str) -> dict[str, str]:
    """``name: description`` pairs of a google-style ``Attributes:`` section."""
    out: dict[str, str] = {}
    lines = doc.split("Attributes:", 1)[-1].splitlines()[1:]
    base, current = None, None
    for line in lines:
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        base = indent if base is None else base
        m = re.match(r"^(\w+): (.*)$", line.strip())
        if indent < base:
            break
        if indent == base and m:
            current = m.group(1)
            out[current] = m.group(2).strip()
        elif current:
            out[current] += " " + line.strip()
    return {k: _rst_to_myst(v) for k, v in out.items()}


def _rst_to_myst(text: str) -> str:
    """Docstring reST (````code````, ``:class:`X```) as MyST inline markup."""
    return re.sub(r":(class|func|meth|attr|mod|data|exc):`", r"{py:\1}`", text.replace("``", "`"))


#: Descriptions for fields their class's docstring lacks (taken from the code that uses them); report upstream.
UNDOCUMENTED_FIELDS = {
    "EvalSettings.extra_env_kwargs": "extra keyword arguments of every `gymnasium.make` in the harness "
    "(`dexbench.eval.settings.make_eval_env`; missing from the class docstring)",
}


def _described_fields(cls: type) -> dict[str, str]:
    """Descriptions of every dataclass field of ``cls`` and its bases (a field without one fails the build)."""
    descs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):  # a subclass's description of a field wins over its base's
        descs.update(_attribute_docs(klass.__doc__ or "") if dataclasses.is_dataclass(klass) else {})
    for key, text in UNDOCUMENTED_FIELDS.items():
        owner, _, name = key.partition(".")
        if owner == cls.__qualname__ and name not in descs:
            descs[name] = text
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in descs]
    if missing:
        raise RuntimeError(f"{cls.__qualname__}'s docstring describes no {missing} (Attributes: section)")
    return descs


def _version_history(doc: str) -> str:
    """The bullet list under "Version history" in the env module docstring, as Markdown."""
    part = doc.split("Version history", 1)[-1]
    bullets, current = [], None
    for line in part.splitlines():
        if line.startswith("- "):
            current = [line[2:].strip()]
            bullets.append(current)
        elif current is not None and line.startswith("  ") and line.strip():
            current.append(line.strip())
        elif current is not None and not line.strip():
            current = None
    if not bullets:
        raise RuntimeError("no version history found in dexbench.envs.hand_env's docstring")
    return "\n".join("- " + _rst_to_myst(" ".join(b)) for b in bullets) + "\n"
