"""Waveforms a person can read: the VCD path checks, the clean-up of simulator VCDs, and the GTKWave
save file (``.gtkw``) that opens a waveform on the program's run.

* :func:`check_path` — ``--vcd PATH`` must name a file that can be written (not a directory, in
  an existing, writable directory); a :class:`~microasm.errors.UsageError` otherwise, before any
  simulation runs.
* :class:`Output` — the VCD and the ``.gtkw`` are written under temporary names beside the target
  and renamed only when both are complete, so a failed run leaves nothing half-written.
* :func:`clean_vcd` — Amaranth's VCD with readable names: unnamed wires (``$signal``) left out, a
  de-duplicated name ``x$12`` written ``x_12``, a struct field ``\\i_insn.a_op`` written
  ``i_insn.a_op`` (GTKWave shows it under ``i_insn``, as in the Verilator VCD).  Verilator VCDs
  are made readable in the Verilog: ``rtl.sim.verilator.readable_names``.
* :func:`write_gtkw` — the view: the probes of :func:`rtl.core.waveform_probes` in groups
  (sequencer, instruction fields by slot, each unit, register-file write ports, memory port,
  host bus) under short aliases, floating-point buses and ISA fields shown as numbers and names
  through the translate-filter process ``microasm/gtkw_filter.py`` (started by GTKWave through its
``#!/usr/bin/env python3`` line), zoomed to the program's run
  with markers A (start) and B (halt).
"""

import math
import os
import re
from pathlib import Path

from .errors import UsageError

__all__ = ["check_path", "Output", "clean_vcd", "read_vars", "rap_scope", "write_gtkw", "view_rows",
           "FILTER", "WAVE_WIDTH_PX"]

FILTER = Path(__file__).resolve().parent / "gtkw_filter.py"
WINDOW = (1600, 1000)          # GTKWave window size in the save file (pixels)
SIGNALS_WIDTH = 330            # width of the signal-name pane
WAVE_WIDTH_PX = WINDOW[0] - SIGNALS_WIDTH - 80   # what is left for the waves (scroll bar, borders)
# GTKWave shows 2**-zoom / ZOOM_UNIT_PX time units per pixel (measured on GTKWave 3.3).
ZOOM_UNIT_PX = 200


def check_path(path):
    """``path`` as a :class:`Path` if a waveform (and the ``.gtkw`` beside it) can be written there."""
    path = Path(path)
    if path.suffix == ".gtkw":
        raise UsageError(f"--vcd {path}: name the waveform file (.vcd); the .gtkw is written beside it")
    parent = path.parent
    for p in (path, path.with_suffix(".gtkw")):
        if p.is_dir():
            raise UsageError(f"--vcd {path}: {p} is a directory; give a file name such as {p / 'run.vcd'}")
    if parent.exists() and not parent.is_dir():
        raise UsageError(f"--vcd {path}: {parent} is not a directory")
    if not parent.is_dir():
        raise UsageError(f"--vcd {path}: directory {parent} does not exist")
    probe = parent / f".{path.name}.{os.getpid()}.probe"
    try:
        with open(probe, "w"):
            pass
        probe.unlink()
    except OSError as e:
        raise UsageError(f"--vcd {path}: cannot write in {parent} ({e.strerror or e})") from None
    return path


class Output:
    """Temporary names for a waveform ``path`` and its ``.gtkw``; :meth:`commit` renames them into
    place, :meth:`discard` (also on leaving a ``with`` block by an exception) removes them."""

    def __init__(self, path):
        self.path = check_path(path)
        self.gtkw = self.path.with_suffix(".gtkw")
        tag = f"{os.getpid()}.tmp"
        self.tmp_vcd = self.path.with_name(f".{self.path.name}.{tag}")
        self.tmp_gtkw = self.gtkw.with_name(f".{self.gtkw.name}.{tag}")

    def commit(self):
        os.replace(self.tmp_vcd, self.path)
        os.replace(self.tmp_gtkw, self.gtkw)

    def discard(self):
        for p in (self.tmp_vcd, self.tmp_gtkw):
            p.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is not None:
            self.discard()


# --------------------------------------------------------------------------------------------
# VCD clean-up and reading
# --------------------------------------------------------------------------------------------

_VAR = re.compile(r"\$var\s+(\S+)\s+(\d+)\s+(\S+)\s+(\S+)(\s+\[[^\]]*\])?\s+\$end")


def clean_vcd(src, dst):
    """Copy the VCD ``src`` to ``dst`` with readable names (see the module doc); return the number
    of variables left out."""
    src, dst = Path(src), Path(dst)
    with open(src) as f, open(dst, "w") as out:
        header = []
        for line in f:
            header.append(line)
            if "$enddefinitions" in line:
                break
        text, dropped = _clean_header("".join(header))
        out.write(text)
        if not dropped:
            for chunk in iter(lambda: f.read(1 << 20), ""):
                out.write(chunk)
            return 0
        for line in f:
            if line[0] in "01xzXZ":
                ident = line[1:].rstrip("\n")
            elif line[0] in "bBrRsS":
                ident = line.rstrip("\n").rpartition(" ")[2]
            else:
                ident = None
            if ident not in dropped:
                out.write(line)
    return len(dropped)


def _clean_header(text):
    """The header with readable names, and the id codes of the variables left out.  The VCD
    writer of ``pyvcd`` (Amaranth's) puts each declaration on its own line."""
    kept, dropped = set(), set()
    scopes = [set()]
    lines = []
    for line in text.splitlines(keepends=True):
        stripped = line.strip()
        m = _VAR.fullmatch(stripped)
        if stripped.startswith("$scope"):
            scopes.append(set())
        elif stripped.startswith("$upscope"):
            scopes.pop()
        elif m:
            kind, size, ident, ref, rng = m.groups()
            if ref.startswith("$"):
                dropped.add(ident)
                continue
            kept.add(ident)
            new = ref.replace("$", "_")
            if new.startswith("\\") and "[" not in new:
                new = new[1:]             # a struct field "\\i_insn.a_op": as Verilator writes it
            while new in scopes[-1]:
                new += "_"
            scopes[-1].add(new)
            line = f"$var {kind} {size} {ident} {new}{rng or ''} $end\n"
        lines.append(line)
    return "".join(lines), dropped - kept


def read_vars(path):
    """``{full name: width}`` of the variables a VCD declares (read with ``vcd.reader``)."""
    from vcd.reader import TokenKind, tokenize
    names = {}
    scope = []
    with open(path, "rb") as f:
        for tok in tokenize(f):
            if tok.kind is TokenKind.SCOPE:
                scope.append(tok.scope.ident)
            elif tok.kind is TokenKind.UPSCOPE:
                scope.pop()
            elif tok.kind is TokenKind.VAR:
                names[".".join((*scope, tok.var.reference))] = tok.var.size
            elif tok.kind is TokenKind.ENDDEFINITIONS:
                break
    return names


def rap_scope(names):
    """The hierarchical name of the RAP instance: the scope that holds the probe ``seq_i_pc``."""
    hits = sorted((n[:-len(".seq_i_pc")] for n in names if n.endswith(".seq_i_pc")), key=len)
    if not hits:
        raise ValueError("the waveform has no RAP probes (no variable named seq_i_pc)")
    return hits[0]


# --------------------------------------------------------------------------------------------
# GTKWave save file
# --------------------------------------------------------------------------------------------

def _filter_command(kind):
    """The translate-filter command line for a probe kind (``None`` or "dec": no filter)."""
    import enum
    if kind == "float":
        return f"{FILTER} float"
    if isinstance(kind, type) and issubclass(kind, enum.Enum):
        mode = "flags" if issubclass(kind, enum.Flag) else "enum"
        return f"{FILTER} {mode}:" + ",".join(f"{int(m)}={m.name}" for m in kind)
    return None


def _label(group, name):
    """A probe's alias: its name without the group's prefix (``fadd_o_result`` -> ``o_result``,
    ``rf_wdata_c2`` in the group of port c2 -> ``data``)."""
    if group[0] == "register writes":
        return {"we": "we", "waddr": "addr", "wdata": "data"}[name.split("_")[1]]
    for prefix in ("seq_", "insn_", "csr_", "rf_", "dmem_", "bus_"):
        if name.startswith(prefix):
            return name[len(prefix):] if prefix not in ("csr_", "bus_") else name
    if group[0] == "units" and name.startswith(group[1] + "_"):
        return name[len(group[1]) + 1:]
    return name


def view_rows(units=None):
    """The rows of the view: ``(group path, probe name, label, kind)``, from ``rtl.core``."""
    from rtl.core import waveform_probes
    return [(g, n, _label(g, n), k) for g, n, k in waveform_probes(units)]


def _zoom(span):
    """GTKWave's zoom for ``span`` time units across the wave pane."""
    return -math.log2(max(span, 1) * ZOOM_UNIT_PX / WAVE_WIDTH_PX)


def write_gtkw(gtkw_path, vcd_path, window, units=None, names=None, shown=None):
    """Write the save file ``gtkw_path`` for the waveform ``vcd_path`` (``names``: its variables, as
    :func:`read_vars` returns them).  ``window`` is ``(start, halt)`` in the VCD's time units: the
    view shows the run with a margin, marker A on the start, marker B on the halt.  ``shown``, an
    :class:`Output`, gives the final paths written into the file (default: the paths given).  Every probe must
    be in the VCD; a missing one is an error, not a blank row."""
    from vcd.gtkw import GTKWColor, GTKWSave
    names = read_vars(vcd_path) if names is None else names
    scope = rap_scope(names)
    start, halt = window
    margin = max((halt - start) // 20, 1)
    rows = view_rows(units)
    missing = [n for _g, n, _l, _k in rows if f"{scope}.{n}" not in names]
    if missing:
        raise ValueError(f"the waveform {vcd_path} lacks the probes {', '.join(missing)}")
    with open(gtkw_path, "w") as f:
        save = GTKWSave(f)
        save.comment("written by microasm (microasm/waves.py): the program's run, from START (marker A) "
                     "to the halt (marker B)")
        save.dumpfile(str(Path(shown.path if shown else vcd_path).resolve()))
        save.savefile(str(Path(shown.gtkw if shown else gtkw_path).resolve()))
        save.timestart(max(start - margin, 0))
        save.zoom_markers(_zoom(halt - start + 2 * margin), start, a=start, b=halt)
        save.size(*WINDOW)
        save.pos(-1, -1)
        save.signals_width(SIGNALS_WIDTH)
        save.sst_expanded(False)
        save.treeopen(scope)
        _traces(save, rows, scope, names, GTKWColor)
    return gtkw_path


_COLORS = {"i_valid": "yellow", "o_valid": "green", "issue": "yellow", "we": "orange"}


def _traces(save, rows, scope, names, colors):
    open_groups = []
    for group, name, label, kind in rows:
        common = 0
        while common < min(len(open_groups), len(group)) and open_groups[common] == group[common]:
            common += 1
        while len(open_groups) > common:
            save.end_group(open_groups.pop())
        while len(open_groups) < len(group):
            save.begin_group(group[len(open_groups)])
            open_groups.append(group[len(open_groups)])
        width = names[f"{scope}.{name}"]
        full = f"{scope}.{name}" + (f"[{width - 1}:0]" if width > 1 else "")
        color = _COLORS.get(label)
        save.trace(full, alias=label, datafmt="dec" if kind == "dec" else "hex",
                   color=getattr(colors, color) if color else None,
                   translate_filter_proc=_filter_command(kind))
    while open_groups:
        save.end_group(open_groups.pop())
