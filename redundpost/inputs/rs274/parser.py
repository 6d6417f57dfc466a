"""Streaming G-code parser: text lines -> :class:`Block` objects, one line at a time.

The syntax is defined by ``grammars/gcode.lark`` (shipped as ``redundpost.grammars``), parsed with
Lark's LALR(1) parser and contextual lexer. The transformer is applied during parsing, so each line
becomes a :class:`Block` directly (no parse tree), and memory stays flat in program length.

Program-level rules handled here (they span lines, the grammar is per line):

- blank lines are skipped (not blocks);
- a ``%`` line is allowed only as the first non-blank line; then the next ``%`` line closes the
  program and everything after it is ignored; a missing closing ``%`` is an error;
- line ends ``\\n`` and ``\\r\\n`` are accepted; input must be UTF-8.

Anything the grammar does not match is a :class:`~redundpost.errors.GcodeError`
``FILE:LINE:COL: message`` (1-based line and column), never another exception.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from redundpost.cachedir import lark_cache_file, load_entry, package_digest, store_entry
from redundpost.errors import GcodeError, RedundpostError
from redundpost.inputs.source import MAX_LINE_BYTES, open_source

WORD_LETTERS = frozenset("GMFSTXYZABCIJKRPHQ")
"""Letters the grammar accepts as words (N is the line number, handled separately)."""


MAX_NUMBER = 1e12
"""Largest magnitude of a word's number (F, S, T, P, ...): beyond it no program means what it says."""
MAX_COORDINATE = 1e9
"""Largest X Y Z I J K R, mm (1000 km; the float spacing there is still 1e-7 mm)."""
MAX_ANGLE = 1e6
"""Largest A B C, deg (the float spacing there is 1e-10 deg; 1e300 deg has no angle left)."""
MAX_N_DIGITS = 15
"""Most digits of an N line number (Python refuses int() of 4300 digits with a ValueError)."""
_MAX_VALUE = {**{c: MAX_COORDINATE for c in "XYZIJKR"}, **{c: MAX_ANGLE for c in "ABC"}}


def _range_message(letter: str, text: str) -> str:
    limit = _MAX_VALUE.get(letter, MAX_NUMBER)
    unit = " mm" if letter in "XYZIJKR" else " deg" if letter in "ABC" else ""
    return f"number {text[:20]!r}{'...' if len(text) > 20 else ''} is out of range for {letter} (|value| <= {limit:g}{unit})"


class Word(NamedTuple):
    """One word: ``letter`` upper case, ``value`` as written (units are the interpreter's job).

    ``text`` is the number as written (leading spaces removed), ``column`` the 1-based column of
    the letter. (A NamedTuple rather than a dataclass: it is built 10^6 times per second.)
    """

    letter: str
    value: float
    text: str
    column: int


class Comment(NamedTuple):
    """A comment: ``text`` without its ``( )`` or ``;`` delimiters; ``column`` of its opening char."""

    text: str
    column: int


@dataclass(frozen=True, slots=True)
class Block:
    """One parsed line (block) of a program.

    - ``line``: 1-based source line.
    - ``words``: the words in source order (letters G M F S T X Y Z A B C I J K R P H Q).
    - ``comments``: the comments in source order (their ``column`` orders them among ``words``).
    - ``block_delete``: the line starts with ``/``.
    - ``line_number``: the value of its ``N`` word, or None.
    - ``percent``: this is a ``%`` marker line (the parser consumes these; never yielded).
    """

    line: int
    words: tuple[Word, ...] = ()
    comments: tuple[Comment, ...] = ()
    block_delete: bool = False
    line_number: int | None = None
    percent: bool = False


if TYPE_CHECKING:  # lark is imported where a line needs the LALR parser (most never do: _FastPath)
    from lark import Lark, Token
    from lark.exceptions import UnexpectedInput


class _BlockBuilder:
    """Builds the :class:`Block` of one line while the LALR parser reduces (no tree is built); a
    lark ``Transformer`` once :func:`_transformer` mixes it in."""

    line = 0

    def start(self, children: list[Token]) -> Block:
        words: list[Word] = []
        comments: list[Comment] = []
        block_delete = False
        line_number = None
        for tok in children:
            kind = tok.type
            if kind == "WORD":
                words.append(_word(tok))
            elif kind == "COMMENT":
                text = tok.value[1:-1] if tok.value[0] == "(" else tok.value[1:]
                comments.append(Comment(text, tok.column))
            elif kind == "LINE_NUMBER":
                if len(tok.value) > MAX_N_DIGITS + 1:
                    raise _Refusal(f"line number with more than {MAX_N_DIGITS} digits", tok.column)
                line_number = int(tok.value[1:])
            elif kind == "BLOCK_DELETE":
                block_delete = True
            else:  # PERCENT
                return Block(self.line, percent=True)
        return Block(self.line, tuple(words), tuple(comments), block_delete, line_number)


def _word(tok: Token) -> Word:
    """A WORD token -> :class:`Word`; refuses numbers too large to be finite."""
    raw = tok.value
    text = raw[1:].lstrip(" \t")
    value = float(text)
    letter = raw[0].upper()
    if not abs(value) <= _MAX_VALUE.get(letter, MAX_NUMBER):
        raise _Refusal(_range_message(letter, text), tok.column)
    return Word(raw[0].upper(), value, text, tok.column)


class _Refusal(Exception):
    """Raised inside the transformer; turned into a GcodeError by :func:`parse_line`."""

    def __init__(self, message: str, column: int) -> None:
        super().__init__(message)
        self.message = message
        self.column = column


@lru_cache(maxsize=1)
def _transformer() -> _BlockBuilder:
    """The block transformer, a lark ``Transformer`` (lark imported on first use)."""
    from lark import Transformer

    return type("_ToBlock", (_BlockBuilder, Transformer), {})()


def _grammar() -> str:
    return (resources.files("redundpost.grammars") / "gcode.lark").read_text(encoding="utf-8")


@lru_cache(maxsize=1)
def _lark() -> Lark:
    """The LALR parser built from the shipped grammar, with the block transformer built in."""
    from lark import Lark

    text = _grammar()
    return Lark(text, parser="lalr", lexer="contextual", transformer=_transformer(),
                cache=lark_cache_file(text, "gcode"))  # built once per user (redundpost.cachedir)


class _FastPath:
    """Regular expressions assembled from the grammar's own terminals (WORD, COMMENT, ...).

    The block rule ``["/"] [N] {WORD | COMMENT}*`` with ignored blanks is a regular language, so a
    line made only of these terminals is tokenised with one regex scan instead of Lark's token-by-
    token LALR loop (about 4x faster). Any line the scan does not fully cover (a bad character, a
    ``%``, a misplaced N, ...) goes to the LALR parser, which gives the result or the error. The
    fast path therefore accepts a subset of the grammar's language and never defines syntax;
    tests check that both paths give identical blocks.
    """

    def __init__(self, prefix: str, items: str) -> None:
        self.patterns = {"prefix": prefix, "items": items}
        self.prefix = re.compile(prefix)
        self.items = re.compile(items)

    @classmethod
    def of(cls, parser: Lark) -> "_FastPath":
        """The patterns of the parser's terminals."""
        def rx(name: str) -> str:
            return str(parser.get_terminal(name).pattern.to_regexp())

        ignore = "|".join(rx(name) for name in parser.lexer_conf.ignore)  # also set on a cached parser
        blank = f"(?:{ignore})*"
        return cls(f"{blank}({rx('BLOCK_DELETE')})?{blank}({rx('LINE_NUMBER')})?{blank}",
                   f"((?:{ignore})*)(?:({rx('WORD')})|({rx('COMMENT')})|\\Z)")


@lru_cache(maxsize=1)
def _fast() -> _FastPath:
    """The fast path's patterns: from the per-user cache (named by the grammar's text and lark's
    version), else from the parser's terminals and stored there, so a run whose lines all take the
    fast path (or the compiled scanner) never imports lark."""
    text = _grammar()
    name = f"gcode-{hashlib.sha256((text + package_digest('lark')).encode('utf-8')).hexdigest()[:16]}.json"
    stored = load_entry("fastpath", name)
    if isinstance(stored, dict) and isinstance(stored.get("prefix"), str) and isinstance(stored.get("items"), str):
        try:
            return _FastPath(stored["prefix"], stored["items"])
        except re.error:  # a damaged entry: built again below
            pass
    fast = _FastPath.of(_lark())
    store_entry("fastpath", name, fast.patterns)
    return fast


def parse_line(text: str, line: int = 1, file: str = "<input>") -> Block:
    """Parse one line (without its line end) into a :class:`Block`; GcodeError if malformed."""
    block = _parse_fast(text, line, file)
    if block is not None:
        return block
    from lark.exceptions import UnexpectedInput, VisitError

    _transformer().line = line  # type: ignore[attr-defined]
    try:
        return _lark().parse(text)  # type: ignore[no-any-return]
    except UnexpectedInput as err:
        column = max(int(getattr(err, "column", 1) or 1), 1)
        message, column = _explain(text, err, column)
        raise GcodeError(message, file, line, column) from None
    except _Refusal as err:
        raise GcodeError(err.message, file, line, err.column) from None
    except VisitError as err:
        orig = err.orig_exc
        if isinstance(orig, _Refusal):
            raise GcodeError(orig.message, file, line, orig.column) from None
        raise GcodeError(f"cannot parse: {orig}", file, line, 1) from None


def _parse_fast(text: str, line: int, file: str) -> Block | None:
    """The block of a line made only of grammar terminals, or None to use the LALR parser.

    ``findall`` returns (blank, word, comment) per item (the last one: trailing blanks at the end);
    they must cover the whole line (their lengths add up to the line's), otherwise the line goes
    to the LALR parser.
    """
    fast = _fast()
    head = fast.prefix.match(text)
    pos = head.end()  # type: ignore[union-attr]  # the prefix pattern always matches
    words: list[Word] = []
    comments: list[Comment] = []
    new = tuple.__new__
    for blank, word, comment in fast.items.findall(text, pos):
        pos += len(blank)
        if word:
            number = word[1:].lstrip(" \t")
            words.append(new(Word, (word[0].upper(), float(number), number, pos + 1)))
            pos += len(word)
        elif comment:
            text_ = comment[1:-1] if comment[0] == "(" else comment[1:]
            comments.append(new(Comment, (text_, pos + 1)))
            pos += len(comment)
    if pos != len(text):
        return None
    for word_ in words:
        if not abs(word_.value) <= _MAX_VALUE.get(word_.letter, MAX_NUMBER):
            raise GcodeError(_range_message(word_.letter, word_.text), file, line, word_.column)
    delete, number_word = head.group(1, 2)  # type: ignore[union-attr]
    line_number = None
    if number_word:
        if len(number_word) > MAX_N_DIGITS + 1:
            raise GcodeError(f"line number with more than {MAX_N_DIGITS} digits", file, line, head.start(2) + 1)  # type: ignore[union-attr]
        line_number = int(number_word[1:])
    return Block(line, tuple(words), tuple(comments), delete is not None, line_number)

def _explain(text: str, err: UnexpectedInput, column: int) -> tuple[str, int]:
    """A human message and its column for where the grammar stopped matching (1-based)."""
    from lark.exceptions import UnexpectedCharacters, UnexpectedToken

    if isinstance(err, UnexpectedToken) and err.token.type != "$END":
        return _explain_token(err.token), column
    if not isinstance(err, UnexpectedCharacters):
        return "unexpected end of block", column
    after = column
    while after < len(text) and text[after] in " \t":
        after += 1
    if text[column - 1].isalpha() and after < len(text) and text[after] in "#[":
        return _CHAR_MESSAGES[text[after]], after + 1
    return _explain_char(text, column - 1), column


def _explain_token(tok: Token) -> str:
    """A valid token in a place the grammar does not allow it."""
    if tok.type == "LINE_NUMBER":
        return "N line number is only allowed at the start of a block"
    if tok.type == "BLOCK_DELETE":
        return "'/' block delete is only allowed as the first character of a block"
    if tok.type == "PERCENT":
        return "'%' must stand alone on its line"
    return f"unexpected {tok.value!r}"


_CHAR_MESSAGES = {
    "#": "parameters ('#') are not supported",
    "[": "expressions ('[ ]') are not supported",
    "]": "expressions ('[ ]') are not supported",
    "=": "assignments ('=') are not supported",
    ")": "')' without an opening '('",
    "%": "'%' must stand alone on its line",
    "/": "'/' block delete is only allowed as the first character of a block",
}


def _explain_char(text: str, index: int) -> str:
    """The grammar could not match any token at ``text[index]``."""
    char = text[index] if index < len(text) else ""
    if char in _CHAR_MESSAGES:
        return _CHAR_MESSAGES[char]
    if char == "(":
        rest = text[index + 1 :]
        closing, nested = rest.find(")"), rest.find("(")
        if closing < 0:
            return "unclosed comment: '(' without ')' on this line"
        if 0 <= nested < closing:
            return "nested comments are not supported"
    if char.isalpha():
        return _explain_letter(text, index)
    if char.isdigit() or char in "+-.":
        return _explain_number(text, index)
    return f"unexpected character {char!r}"


def _explain_letter(text: str, index: int) -> str:
    """A letter that does not start a valid word."""
    char = text[index]
    previous = text[index - 1] if index > 0 else ""
    if char in "eE" and (previous.isdigit() or previous == "."):
        return "exponent numbers (like 1e3) are not supported"
    run = _letter_run(text, index)
    upper = char.upper()
    if text[index + 1 :].lstrip(" \t").startswith("="):
        return f"assignments ({char}=...) are not supported"
    if upper == "O" and (len(run) == 1 or run.upper().startswith("O")) and _is_oword(text, index):
        return "o-words (subroutines, loops, conditions) are not supported"
    if len(run) > 2 and run[:3].isalpha():
        return f"unsupported statement {run!r} (controller dialect keywords are not supported)"
    if upper == "N":
        return "N line number is only allowed at the start of a block, followed by digits"
    if upper not in WORD_LETTERS:
        return f"unknown word letter {char!r}"
    return f"word {char!r} must be followed by a number"


def _letter_run(text: str, index: int) -> str:
    """The run of letters, digits and '_' starting at ``index`` (a keyword candidate)."""
    end = index
    while end < len(text) and (text[end].isalnum() or text[end] == "_") and end - index < 20:
        end += 1
    return text[index:end]


def _is_oword(text: str, index: int) -> bool:
    """``o100 while``, ``O<name> sub``: an o-word starts with O then digits or '<'."""
    rest = text[index + 1 : index + 2]
    return rest.isdigit() or rest == "<"


def _explain_number(text: str, index: int) -> str:
    """A number that does not follow a word letter, or a malformed number."""
    if text[index] in "+-" and index + 1 < len(text) and text[index + 1] in " \t":
        return "a sign must be followed directly by the digits"
    return "number without a word letter (spaces inside a number are not supported)"


class ProgramLines:
    """The program-level rules across lines (blank lines, ``%``) for one program, line by line."""

    def __init__(self, file: str = "<input>") -> None:
        self.file = file
        self.seen_block = False
        self.percent_open = False
        self.closed = False  # the closing % was read: nothing after it is read

    def block(self, raw: str, number: int) -> Block | None:
        """The block of line ``number`` (line end optional), or None (blank, ``%``)."""
        text = raw.rstrip("\r\n")
        if not text.strip(" \t"):
            return None
        block = parse_line(text, number, self.file)
        if block.percent:
            if self.percent_open:
                self.closed = True
                return None
            if self.seen_block:
                column = text.index("%") + 1
                raise GcodeError("'%' is only allowed as the first line and, when the program starts "
                                 "with one, as its closing line", self.file, number, column)
            self.percent_open = True
            self.seen_block = True
            return None
        self.seen_block = True
        return block

    def finish(self, last: int) -> None:
        """At the end of the input (``last``: the number of lines read): a missing closing ``%``."""
        if self.percent_open and not self.closed:
            raise GcodeError("program starts with '%' but has no closing '%' line", self.file, last + 1, 1)


def parse_lines(lines: Iterable[str], file: str = "<input>") -> Iterator[Block]:
    """Parse lines (line ends optional) into blocks, lazily; handles blank lines and ``%``.

    Raises :class:`~redundpost.errors.GcodeError` at the first malformed line.
    """
    rules = ProgramLines(file)
    number = 0
    for number, raw in enumerate(lines, start=1):
        block = rules.block(raw, number)
        if rules.closed:
            return
        if block is not None:
            yield block
    rules.finish(number)


def parse_text(text: str, file: str = "<input>") -> Iterator[Block]:
    """Parse a whole program held in a string (convenience for tests and small inputs)."""
    lines = text.split("\n")
    if lines and not lines[-1]:
        lines.pop()  # a final line end does not start another line (as when reading a file)
    return parse_lines(lines, file)




def read_lines(path: str | Path) -> Iterator[str]:
    """Yield the lines of a UTF-8 file one by one (streaming); GcodeError at a non-UTF-8 line or at
    a line longer than :data:`MAX_LINE_BYTES`.

    A missing or unreadable file is a :class:`~redundpost.errors.RedundpostError` naming it.
    """
    name = str(path)
    handle = open_binary(path)
    try:
        for number, raw in enumerate(_read_raw(handle, name), start=1):
            if number == 1 and raw.startswith(b"\xef\xbb\xbf"):
                raw = raw[3:]  # a UTF-8 byte order mark, as Windows CAM posts often write
            yield decode_line(raw, name, number)
    finally:
        handle.close()


def open_binary(path: str | Path) -> object:
    """The file opened for binary reading (:func:`~redundpost.inputs.source.open_source`: a pipe or
    FIFO read once and buffered); RedundpostError naming it when it cannot be."""
    try:
        return open_source(path)
    except OSError as err:
        raise RedundpostError(f"{path}: cannot read file: {err.strerror or err}") from None


def line_too_long(name: str, number: int) -> GcodeError:
    """The error of a line longer than :data:`MAX_LINE_BYTES`."""
    return GcodeError(f"line longer than {MAX_LINE_BYTES:,} bytes (the limit for one line)",
                      name, number, MAX_LINE_BYTES + 1)


def _read_raw(handle: object, name: str) -> Iterator[bytes]:
    """Binary lines of an open file; read errors (a directory, I/O) become RedundpostError."""
    number = 0
    try:
        while True:
            raw = handle.readline(MAX_LINE_BYTES + 1)  # type: ignore[attr-defined]
            if not raw:
                return
            number += 1
            if len(raw) > MAX_LINE_BYTES:
                raise line_too_long(name, number)
            yield raw
    except OSError as err:
        raise RedundpostError(f"{name}: cannot read file: {err.strerror or err}") from None


def decode_line(raw: bytes, name: str, number: int) -> str:
    """Decode one line as UTF-8; the error names the column of the first bad byte."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        column = len(raw[: err.start].decode("utf-8", errors="replace")) + 1
        raise GcodeError("file is not valid UTF-8 text", name, number, column) from None


def parse_file(path: str | Path) -> Iterator[Block]:
    """Parse a G-code file lazily, block by block (memory flat in program length)."""
    return parse_lines(read_lines(path), str(path))
