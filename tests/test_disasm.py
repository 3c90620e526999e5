"""Disassemble-then-assemble is the identity on every program in the repository."""

import random

import pytest

from microasm.assembler import assemble_file, assemble_text
from microasm.disasm import disassemble, disassemble_word
from microasm.image import Image
from rtl import isa

from .conftest import ROOT

PROGRAMS = sorted(p for p in ROOT.rglob("*.uasm")
                  if "sim_out" not in p.parts and not p.name.startswith("err_") and ".git" not in p.parts)


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: str(p.relative_to(ROOT)))
def test_roundtrip(path):
    img = assemble_file(path)
    text = disassemble(img)
    again = assemble_text(text, f"disasm of {path.name}")
    assert again.ucode == img.ucode
    assert again.data == img.data
    assert again.entry == img.entry
    assert again.format == img.format
    # and through the bare microcode hex file, as `microasm disasm IMAGE.hex` sees it
    bare = Image.from_ucode_hex(img.ucode_hex(), fmt=img.format)
    assert assemble_text(disassemble(bare)).ucode == img.ucode


def test_programs_found():
    assert len(PROGRAMS) >= 5


@pytest.mark.parametrize("seed", range(5))
def test_arbitrary_words_roundtrip(seed):
    """Any word, junk in unused fields included, disassembles to text that encodes back to it
    (words without a canonical form come back as .raw)."""
    rng = random.Random(seed)
    words = [rng.getrandbits(isa.WORD_BITS) for _ in range(200)]
    words += [isa.encode({"a_op": isa.AOp.ADD, "a_d": rng.randrange(64), "a_s1": 3, "a_s2": 4,
                          "sq_op": isa.SeqOp.BR, "sq_cond": isa.Cond.NZ, "sq_target": rng.randrange(200)})
              for _ in range(20)]
    # LOOP words with the hints of their address (a body of one word at every other one)
    words += [isa.with_loop_hints(isa.encode({"sq_op": isa.SeqOp.LOOP, "sq_count": rng.randrange(1, 4),
                                              "sq_target": len(words) + k + 1 + k % 2}), len(words) + k)
              for k in range(20)]
    text = "\n".join(disassemble_word(w, pc=a) for a, w in enumerate(words))
    again = assemble_text(text, check=False, ucode_depth=65536, dmem_depth=65536)
    assert again.ucode == words
    canonical = [a for a, w in enumerate(words) if not disassemble_word(w, pc=a).startswith(".raw")]
    assert len(canonical) >= 40 and set(range(len(words) - 20, len(words))) <= set(canonical)
    # without its address a LOOP word has no canonical form (its sq_body1 hint depends on it)
    assert disassemble_word(words[-1]).startswith(".raw")
