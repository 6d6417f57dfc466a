"""Variants of a built-in machine for the tests: its TOML with text edits, beside the built-in URDF."""

from __future__ import annotations

from pathlib import Path

MACHINES = Path(__file__).resolve().parents[1] / "redundpost" / "machine" / "builtin"


def builtin_variant(tmp_path: Path, edits: dict[str, str], name: str = "variant.toml",
                    machine: str = "kr500-rail") -> Path:
    """The built-in ``machine``'s TOML written to ``tmp_path / name`` with each ``old -> new`` of
    ``edits`` applied to its first occurrence (each ``old`` must be there) and its urdf path made
    absolute, so the copy loads from anywhere."""
    text = (MACHINES / f"{machine}.toml").read_text()
    urdf = f'urdf = "{machine}.urdf"'
    assert urdf in text
    text = text.replace(urdf, f'urdf = "{(MACHINES / f"{machine}.urdf").as_posix()}"', 1)
    for old, new in edits.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text)
    return path
