"""Recipe overlays (`pneumactl identify --write`): a TOML of [simulated_plant] values that
stand over a rig recipe's, applied as the same overrides `--set` gives (so the recipe's own
validation checks every key and unit)."""

from __future__ import annotations

from pathlib import Path

from ..errors import BadInputFile, UsageError

SECTIONS = ("simulated_plant",)  # what an overlay may say: what the plant is, never what the laws know


def overlay_overrides(path: str | Path) -> list[str]:
    """``section.key=value`` overrides from an overlay file (exit 65 for an unreadable one, 2 for
    a section an overlay may not set)."""
    import tomlkit

    path = Path(path)
    if not path.is_file():
        raise BadInputFile(f"--overlay {path}: no such file")
    try:
        doc = tomlkit.parse(path.read_text())
    except Exception as exc:  # tomlkit raises its own ParseError subclasses
        raise BadInputFile(f"--overlay {path}: not TOML ({exc})") from None
    out = []
    for section, values in doc.items():
        if section not in SECTIONS or not hasattr(values, "items"):
            raise UsageError(f"--overlay {path}: [{section}] cannot be overlaid (an overlay holds [simulated_plant] only)")
        for key, value in values.items():
            text = tomlkit.dumps({"v": value}).split("=", 1)[1].strip()
            out.append(f"{section}.{key}={text}")
    return out
