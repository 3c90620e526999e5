"""Pipelined IEEE-754 units (binary32 and binary64) — see docs/fpu.md.

One module per unit: :mod:`.add` (FPAdd), :mod:`.mul` (FPMul), :mod:`.divsqrt` (FPDivSqrt),
:mod:`.convert` (FPConvert), :mod:`.compare` (FPCompare), :mod:`.sign` (FPSign); shared pieces in
:mod:`.common`; :mod:`.engines` runs TestFloat-style cases through them for ``microasm vectors``.
Import the unit classes from their modules (this package does not import Amaranth eagerly).
"""
