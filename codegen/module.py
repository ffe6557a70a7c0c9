"""A stateful, allocation-free C module for a discrete-time controller: the public face of
the generator (one job per file behind it).

From a :class:`~codegen.spec.ModuleSpec` (CasADi kernels plus names and sizes) the
generator writes:

- ``<prefix>_kernels.c/.h``: the CasADi-generated kernels (init, step, parameter check);
- ``<prefix>.h``/``<prefix>.c``: the public C API (:mod:`codegen.c_header`,
  :mod:`codegen.c_source`): ``<prefix>_init`` and ``<prefix>_step`` with status codes, size
  macros, parameter index macros and defaults; the caller owns every buffer, nothing is
  allocated, printed or kept in mutable globals;
- optionally a closed-loop demo (:mod:`codegen.c_demo`: ``<prefix>_demo.c`` and
  ``<prefix>_plant.c/.h``) that integrates a plant between samples and prints a CSV;
- a ``Makefile`` (:mod:`codegen.makefile`) and ``manifest.json`` (:mod:`codegen.writer`).

A caller that measures the module on its targets generates into a staging folder, records
its measurements (:func:`record_target_entries`) and moves it into place
(:func:`install_module`): separate calls on paths, no callback into the caller.

The generator is deterministic (no time stamps, sorted keys): the same spec gives
byte-identical files.  It knows nothing about robots: names, sizes and documentation
come from the spec.
"""

from .build_module import build_module, build_with_make
from .spec import MODULE_FLAGS, STATUS_CODES, Block, DemoSpec, ModuleSpec, c_number, kernel_names, prepared_kernel_names
from .writer import (compare_dirs, generate_module, install_module, manifest_targets, module_files, module_folder_problem,
                     read_manifest, record_target_entries)

__all__ = ["Block", "DemoSpec", "ModuleSpec", "STATUS_CODES", "MODULE_FLAGS", "c_number", "kernel_names",
           "prepared_kernel_names",
           "generate_module", "record_target_entries", "install_module", "module_files", "module_folder_problem",
           "read_manifest", "manifest_targets", "build_module", "build_with_make", "compare_dirs"]
