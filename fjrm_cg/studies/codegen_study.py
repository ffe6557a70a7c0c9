"""The ``codegen`` command's study: a controller's C module written into a folder (its cross
targets' sizes and emulated cost per step in the manifest), a folder checked byte for byte
against a fresh generation, and the module a user ships (``crosscheck --module``) compared
with the scenario's generation.

This is the one floor that orchestrates the walk of docs/layout.md "The walk of a
controller": the generator, the cross compilers and the emulator are called from here and
call nothing back; the command only prints the records returned.
"""

from __future__ import annotations

import hashlib
import importlib.util
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from codegen.cross import Target, zig_command
from codegen.module import (compare_dirs, generate_module, install_module, manifest_targets, module_files,
                            module_folder_problem, read_manifest, record_target_entries)
from codegen.precision import REALS
from symbolic import Controller, ParameterError, ScenarioParams

from .cmodule import check_controller_module, controller_module_spec, module_prefix
from .target_emulation import EMULATED_TARGETS, step_costs

__all__ = ["EMULATOR_MODULES", "GeneratedModule", "FolderCheck", "ShippedModule", "require_cross_tools",
           "write_module", "check_module", "shipped_module"]

#: The Python modules the emulator needs beside zig cc (the ``cross`` extra).
EMULATOR_MODULES = ("unicorn", "elftools")


@dataclass(frozen=True)
class GeneratedModule:
    """A module written by :func:`write_module`.

    Attributes
    ----------
    folder : where it was written.
    manifest : its ``manifest.json`` entries (the cross targets' sizes and emulated costs
        under ``targets``).
    """

    folder: Path
    manifest: dict = field(repr=False)

    @property
    def prefix(self) -> str:
        return self.manifest["prefix"]


@dataclass(frozen=True)
class FolderCheck:
    """A folder against a fresh generation (:func:`check_module`).

    Attributes
    ----------
    folder : the folder checked.
    differ : the names of its files that differ from the fresh generation, in file order.
    targets : the cross targets its manifest records, measured again for the comparison.
    """

    folder: Path
    differ: tuple[str, ...]
    targets: tuple[str, ...]

    @property
    def passed(self) -> bool:
        return not self.differ


@dataclass(frozen=True)
class ShippedModule:
    """The module a user ships (``crosscheck --module``) against the scenario's generation.

    Attributes
    ----------
    folder : the shipped folder.
    baked, real : what its manifest says it is (the comparison generates the same).
    manifest_sha256 : the hash of its ``manifest.json``, which names every file's hash.
    differ : its files that differ (the manifest compared without the cross targets' entries).
    """

    folder: Path
    baked: bool
    real: str
    manifest_sha256: str
    differ: tuple[str, ...]

    @property
    def matches(self) -> bool:
        return not self.differ

    def as_dict(self) -> dict:
        return {"path": str(self.folder.resolve()), "baked": self.baked, "real": self.real,
                "manifest_sha256": self.manifest_sha256, "matches": self.matches, "differs": list(self.differ)}


def require_cross_tools(option: str, targets: tuple[Target, ...]) -> None:
    """Raise one :class:`~symbolic.ParameterError` naming ``option`` unless zig cc is installed
    and, for a target the emulator runs (:data:`~fjrm_cg.studies.target_emulation.EMULATED_TARGETS`),
    :data:`EMULATOR_MODULES` (the cross extra).  Nothing for no targets."""
    if not targets:
        return
    if zig_command() is None:
        raise ParameterError(f"{option}: zig cc is not installed (pip install 'fjrm-cg[cross]', the ziglang package)")
    if not any(t.name in EMULATED_TARGETS for t in targets):
        return
    missing = [m for m in EMULATOR_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        raise ParameterError(f"{option}: {', '.join(missing)} not installed, needed to run the images in the "
                             "emulator (pip install 'fjrm-cg[cross]')")


def _generate(controller: Controller, scenario: ScenarioParams, out: Path, *, baked: bool, real: str,
              targets: tuple[Target, ...]) -> Path:
    """The module in ``out`` with ``targets``' sizes and, for those the emulator runs, the
    emulated cost per step (:func:`~fjrm_cg.studies.target_emulation.step_costs`) in its
    manifest: generated into a staging folder beside ``out``, measured there, then moved in
    (a failure leaves ``out`` as it was)."""
    spec = controller_module_spec(controller, scenario, baked=baked, real=real)
    if not targets:
        return generate_module(spec, out)
    parent = out.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=parent, prefix=f".{out.resolve().name}.measure-") as tmp:
        staged = generate_module(spec, Path(tmp) / "module", targets=targets)
        costs = step_costs(staged, read_manifest(staged), controller, scenario, Path(tmp) / "emulate")
        record_target_entries(staged, "emulated", costs)
        return install_module(staged, out)


def write_module(controller: Controller, scenario: ScenarioParams, out: Path | str, *, baked: bool = False,
                 real: str = "double", targets: tuple[Target, ...] = ()) -> GeneratedModule:
    """Generate ``controller``'s C module for ``scenario`` into ``out`` (``fjrm-cg codegen``).

    Parameters
    ----------
    out : the module's folder: new, empty, or an earlier module's (else one ParameterError
        names it; files of the user's own are never overwritten).
    baked : compile the parameters in as constants.
    real : the floating-point type, a key of :data:`codegen.precision.REALS`.
    targets : cross targets whose sizes, worst stack frame and (where the emulator runs the
        image) cost per step the manifest records; they need the cross extra.
    """
    out = Path(out)
    problem = module_folder_problem(out)
    if problem is not None:
        raise ParameterError(f"--out {problem}")
    require_cross_tools("--targets", targets)
    folder = _generate(controller, scenario, out, baked=baked, real=real, targets=targets)
    return GeneratedModule(folder=folder, manifest=read_manifest(folder) or {})


def check_module(controller: Controller, scenario: ScenarioParams, folder: Path | str, *, baked: bool = False,
                 real: str = "double") -> FolderCheck:
    """``folder`` against a fresh generation of the same module in a temporary folder, for the
    cross targets its manifest records, their emulated costs measured again
    (``fjrm-cg codegen --check``); nothing is written to ``folder``."""
    folder = Path(folder)
    if not (folder / "manifest.json").is_file():
        raise ParameterError(f"codegen --check: {folder.resolve()} holds no generated module (looked for its "
                             "manifest.json; name the folder with --out)")
    problem = module_folder_problem(folder)
    if problem is not None:
        raise ParameterError(f"--out {problem}")
    recorded = manifest_targets(folder)
    require_cross_tools(f"codegen --check: {folder} records cross targets; checking them", recorded)
    names = module_files(controller_module_spec(controller, scenario, baked=baked, real=real))
    with tempfile.TemporaryDirectory() as tmp:
        fresh = _generate(controller, scenario, Path(tmp) / "module", baked=baked, real=real, targets=recorded)
        differ = compare_dirs(folder, fresh, names)
    return FolderCheck(folder=folder, differ=tuple(differ), targets=tuple(t.name for t in recorded))


def shipped_module(controller: Controller, scenario: ScenarioParams, folder: Path | str, *,
                   real: str) -> ShippedModule:
    """The module in ``folder`` (a ``codegen --out`` folder a user ships) against what
    ``scenario`` generates for ``controller`` (``crosscheck --module``): byte for byte, the
    manifest without its cross-target entries.

    Parameters
    ----------
    scenario : the scenario as ``codegen`` generates it (without a cross-check's horizon).
    real : the precision the cross-check runs; the module must be of it.
    """
    folder = Path(folder)
    manifest = read_manifest(folder) or {}
    try:
        baked, module_real = bool(manifest["baked"]), str(manifest["real"])
    except KeyError:
        raise ParameterError(f"--module {folder}: holds no generated module (no readable manifest.json with "
                             "'baked' and 'real'; name a codegen --out folder)") from None
    if module_real not in REALS:
        raise ParameterError(f"--module {folder}: manifest.json has real = {module_real!r}, not one of "
                             f"{', '.join(REALS)}")
    if module_real != real:
        raise ParameterError(f"--module {folder}: a {module_real} module; cross-check it with --real {module_real}")
    expected = module_prefix(controller, real)
    if manifest.get("prefix") != expected:
        raise ParameterError(f"--module {folder}: a module with prefix {manifest.get('prefix')!r}, not {expected!r}; "
                             "name its controller with --controller")
    differ = check_controller_module(controller, scenario, folder, baked=baked, real=real)
    digest = hashlib.sha256((folder / "manifest.json").read_bytes()).hexdigest()
    return ShippedModule(folder=folder, baked=baked, real=real, manifest_sha256=digest, differ=tuple(differ))
