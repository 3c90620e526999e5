"""RAP's kernel language and compiler.

Kernels are Python functions over a traced scalar (:mod:`microasm.kernels.trace`): running one
builds a DAG of IEEE operations with the robot's parameters folded in.  The compiler
(:mod:`microasm.kernels.compile`) schedules the DAG onto RAP's slots and write ports, allocates
the 64 f-registers (spilling to data memory when it must) and emits ``.uasm`` text that the
assembler accepts.  :func:`microasm.kernels.trace.evaluate_bits` evaluates the same DAG bit for
bit with the golden models: the expected output of every compiled kernel.  The kernel library is
:mod:`microasm.kernels.kernels`; the command line (``robots``, ``compile``, ``eval``,
``report``) is :mod:`microasm.kernels.cli`.  See ``docs/kernels.md``.
"""
