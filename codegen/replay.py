"""The replay helper of a generated module (``<prefix>_replay.c``): k steps in one C call over
recorded measurements, for hardware-in-the-loop replay from a host program
(:meth:`codegen.ctypes_api.CtypesModule.replay`; docs/c-module.md "From Python").  Written
from a module's manifest beside the module, compiled into its host library on request; never
one of the module's files (the committed modules and ``codegen --check`` do not see it).  The
C is ``templates/replay.c.in``."""

from __future__ import annotations

from pathlib import Path

from .errors import CodegenError
from .precision import real_type
from .render import render
from .spec import LIMITED

__all__ = ["replay_file_name", "replay_source", "write_replay"]


def replay_file_name(prefix: str) -> str:
    """``<prefix>_replay.c``."""
    return f"{prefix}_replay.c"


def replay_source(manifest: dict) -> str:
    """The C of ``<prefix>_replay`` for the module ``manifest`` describes: ``<prefix>_step`` of a
    baked module, ``<prefix>_step_prepared`` on a prepared block otherwise."""
    try:
        px, baked = manifest["prefix"], bool(manifest["baked"])
        blocks = [(str(name), int(size)) for name, size in manifest["sizes"]["measurements"]]
        nu = int(manifest["sizes"]["nu"])
        R = real_type(manifest.get("real", "double")).c_type
    except (KeyError, TypeError, ValueError) as exc:
        raise CodegenError(f"replay: the manifest lacks what the helper needs ({exc})") from None
    offsets, off = [], 0
    for _, size in blocks:
        offsets.append(off)
        off += size
    meas = ", ".join(f"yi + {o}" for o in offsets)
    out = f"u + i * {nu}"
    if baked:
        step, prep_param, call = "step", "", f"{px}_step(t[i], {meas}, xi, {out})"
    else:
        step, prep_param = "step_prepared", f"const {R} *prep, "
        call = f"{px}_step_prepared(t[i], {meas}, xi, prep, {out})"
    return render("replay.c.in", prefix=px, PX=px.upper(), R=R, step=step, ny=off, nu=nu, prep_param=prep_param,
                  step_call=call, limited=f"{px.upper()}_LIMITED" if manifest.get("status_codes", {}).get(
                      f"{px.upper()}_LIMITED") == LIMITED else "0")


def write_replay(manifest: dict, folder: Path | str) -> Path:
    """``folder/<prefix>_replay.c`` (the folder created); returns its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / replay_file_name(manifest["prefix"])
    path.write_text(replay_source(manifest), encoding="utf-8")
    return path
