"""Error types shared by the microassembler, the kernel compiler and the command line."""

from dataclasses import dataclass, field


class UsageError(Exception):
    """Command-line misuse: ``microasm`` prints ``microasm: error: <message>`` and exits with 2."""


@dataclass
class Diagnostic:
    """One message about a source location: rendered as ``file:line:col: severity: text``,
    then the source line and a caret under column ``col`` (1-based)."""
    file: str
    line: int
    col: int
    severity: str          # "error" or "warning"
    text: str
    source_line: str = ""

    def render(self) -> str:
        head = f"{self.file}:{self.line}:{self.col}: {self.severity}: {self.text}"
        if not self.source_line:
            return head
        src = self.source_line.rstrip("\n").expandtabs(1)
        return f"{head}\n{src}\n{' ' * max(self.col - 1, 0)}^"


@dataclass
class SourceError(Exception):
    """One or more error diagnostics; nothing was written.  ``str()`` renders them all."""
    diagnostics: list = field(default_factory=list)

    def __str__(self):
        return "\n".join(d.render() for d in self.diagnostics)
