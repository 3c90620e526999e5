"""Tokeniser for ``.uasm`` source lines (one line at a time; columns are 1-based)."""

import re
from dataclasses import dataclass

__all__ = ["Token", "tokenize", "LexError"]


@dataclass(frozen=True)
class Token:
    kind: str      # "ident", "int", "float", "string", "op", "eol"
    text: str
    col: int
    value: object = None


class LexError(Exception):
    def __init__(self, col, text):
        super().__init__(text)
        self.col = col
        self.text = text


_TOKEN = re.compile(r"""
    (?P<ws>[ \t\r\f\v]+)
  | (?P<comment>;.*|//.*)
  | (?P<float>(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)
  | (?P<int>0[xX][0-9a-fA-F_]+|0[bB][01_]+|\d[\d_]*)
  | (?P<ident>\.?[A-Za-z_][A-Za-z0-9_.$]*)
  | (?P<string>"(?:[^"\\]|\\.)*")
  | (?P<op><<|>>|[,:|\[\]+\-*/%()=&^~!])
""", re.VERBOSE)


def tokenize(line: str):
    """Split one source line into tokens; raises LexError(col, text) on a bad character."""
    toks = []
    pos = 0
    n = len(line)
    while pos < n:
        m = _TOKEN.match(line, pos)
        if not m:
            ch = line[pos]
            if ch == '"':
                raise LexError(pos + 1, "unterminated string")
            raise LexError(pos + 1, f"unexpected character {ch!r}")
        kind = m.lastgroup
        text = m.group()
        col = pos + 1
        pos = m.end()
        if kind in ("ws", "comment"):
            continue
        if kind == "int":
            digits = text.replace("_", "")
            try:
                value = int(digits, 0) if digits[:2].lower() in ("0x", "0b") else int(digits, 10)
            except ValueError:
                raise LexError(col, f"malformed number {text!r}") from None
            toks.append(Token("int", text, col, value))
        elif kind == "float":
            toks.append(Token("float", text, col, text))
        elif kind == "string":
            body = text[1:-1]
            value = re.sub(r"\\(.)", r"\1", body)
            toks.append(Token("string", text, col, value))
        else:
            toks.append(Token(kind, text, col))
    toks.append(Token("eol", "", n + 1))
    return toks
