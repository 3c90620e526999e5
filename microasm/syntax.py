"""Assembly-language names shared by the assembler and the disassembler.  The opcodes themselves
come from ``rtl.isa``; this module only names them."""

from rtl.isa import RM, AluOp, Cond, SeqOp

ALU_MNEMONICS = {
    # mnemonic: (op, operand kinds)   d = dest ar, s = source ar, t = second source ar, i = immediate
    "ldi": (AluOp.LDI, "di"),
    "addi": (AluOp.ADDI, "dsi"),
    "adda": (AluOp.ADD, "dst"),
    "suba": (AluOp.SUB, "dst"),
    "cmpi": (AluOp.CMPI, "si"),
    "stride": (AluOp.STRIDE, "di"),
    "ldli": (AluOp.LDLI, "d"),
}
ALU_BY_OP = {op: (name, kinds) for name, (op, kinds) in ALU_MNEMONICS.items()}

SEQ_MNEMONICS = {"jmp": SeqOp.BR, "br": SeqOp.BR, "call": SeqOp.CALL, "ret": SeqOp.RET,
                 "loop": SeqOp.LOOP, "halt": SeqOp.HALT}

COND_NAMES = {"always": Cond.ALWAYS, "z": Cond.Z, "nz": Cond.NZ, "n": Cond.N, "nn": Cond.NN,
              "ft": Cond.FT, "ff": Cond.FF}
COND_BY_VALUE = {v: k for k, v in COND_NAMES.items()}

RM_SUFFIX = {"dyn": RM.DYN, "rne": RM.RNE, "rtz": RM.RTZ, "rdn": RM.RDN, "rup": RM.RUP}
RM_BY_VALUE = {v: k for k, v in RM_SUFFIX.items()}

MEM_MNEMONICS = ("ld", "st")
