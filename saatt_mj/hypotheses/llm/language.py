"""A finite language for the decoder's shared free-text field, and the parser that enforces it.

A :class:`ClauseLanguage` is one clause, or up to ``max_clauses`` clauses joined by
``separator``, then ``end`` (e.g. ``"P3 gave way to W, so it yields, and P1 stands
still."``), where every clause is one of a given list. :class:`FieldLanguageParser`
wraps the answer's JSON-schema parser: outside the field it is that parser; from the
field's opener on it allows only the characters that continue a sentence of the
language (chosen per row from the answer text before the field, so it may depend on
what the row decided), and the field's closing quote once a sentence is complete.

Nothing here knows what the clauses say: the caller builds them (for SAATT,
:mod:`saatt_mj.hypotheses.llm.grounding`).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable
from typing import Any

QUOTE = '"'
# lm-format-enforcer's JSON strings take these escaped; the clauses may not contain them
_FORBIDDEN = frozenset('"\\') | frozenset(chr(c) for c in range(32))


class ClauseLanguage:
    """Sentences of 1..``max_clauses`` clauses from ``clauses``, joined by ``separator``,
    ended by ``end``. States are frozensets of positions (a small NFA: a clause may be a
    prefix of another, and the separator may begin like a clause's continuation)."""

    def __init__(
        self,
        clauses: Iterable[str],
        max_clauses: int = 2,
        separator: str = ", and ",
        end: str = ".",
    ) -> None:
        texts = sorted({c for c in clauses if c})
        if not texts:
            raise ValueError("a clause language needs at least one clause")
        bad = [c for c in texts if _FORBIDDEN & set(c)]
        if bad:
            raise ValueError(f"clauses may not contain quotes, backslashes or controls: {bad[0]!r}")
        if not separator or not end:
            raise ValueError("separator and end must not be empty")
        self.clauses = tuple(texts)
        self.max_clauses = int(max_clauses)
        self.separator = separator
        self.end = end
        self._children: list[dict[str, int]] = [{}]
        self._final: list[bool] = [False]
        for text in texts:
            node = 0
            for ch in text:
                nxt = self._children[node].get(ch)
                if nxt is None:
                    nxt = len(self._children)
                    self._children[node][ch] = nxt
                    self._children.append({})
                    self._final.append(False)
                node = nxt
            self._final[node] = True
        self.start: frozenset = frozenset({("c", 0, 0)})
        self._allowed: dict[frozenset, str] = {}

    @property
    def max_chars(self) -> int:
        """The longest sentence of the language (characters)."""
        longest = max(len(c) for c in self.clauses)
        n = self.max_clauses
        return n * longest + (n - 1) * len(self.separator) + len(self.end)

    def _moves(self, item: tuple) -> Iterable[tuple[str, tuple]]:
        kind = item[0]
        if kind == "c":
            _, k, node = item
            for ch, nxt in self._children[node].items():
                yield ch, ("c", k, nxt)
            if self._final[node]:
                yield self.end[0], ("e", 1)
                if k + 1 < self.max_clauses:
                    yield self.separator[0], ("s", k, 1)
        elif kind == "s":
            _, k, pos = item
            nxt = ("s", k, pos + 1) if pos + 1 < len(self.separator) else ("c", k + 1, 0)
            yield self.separator[pos], nxt
        elif kind == "e" and item[1] < len(self.end):
            yield self.end[item[1]], ("e", item[1] + 1)

    def step(self, state: frozenset, ch: str) -> frozenset:
        """The state after ``ch`` (empty: ``ch`` continues no sentence)."""
        return frozenset(nxt for item in state for c, nxt in self._moves(item) if c == ch)

    def allowed(self, state: frozenset) -> str:
        """The characters that continue a sentence from ``state`` (sorted)."""
        hit = self._allowed.get(state)
        if hit is None:
            hit = self._allowed[state] = "".join(
                sorted({c for item in state for c, _ in self._moves(item)})
            )
        return hit

    def complete(self, state: frozenset) -> bool:
        """Whether a whole sentence has been read."""
        return ("e", len(self.end)) in state

    def accepts(self, text: str) -> bool:
        """Whether ``text`` is a sentence of the language."""
        state = self.start
        for ch in text:
            state = self.step(state, ch)
            if not state:
                return False
        return self.complete(state)


class FieldLanguageParser:
    """``inner`` (an lm-format-enforcer parser of the whole answer), except inside the
    string field that starts after ``opener``: there the characters must continue a
    sentence of ``select(answer text so far)`` (None: the field stays free), and the
    closing quote is allowed once the sentence is complete. Immutable, as lm-format-
    enforcer requires; the field's characters reach ``inner`` when the field closes."""

    def __init__(
        self,
        inner: Any,
        opener: str,
        select: Callable[[str], ClauseLanguage | None],
        text: str = "",
        language: ClauseLanguage | None = None,
        state: frozenset | None = None,
        body: str = "",
        closed: bool = False,
    ) -> None:
        self.inner = inner
        self.opener = opener
        self.select = select
        self.text = text
        self.language = language
        self.state = state
        self.body = body
        self.closed = closed

    @property
    def in_field(self) -> bool:
        return self.state is not None

    # inside the field a space is text, never structural whitespace to skip (_forced_walk)
    literal_whitespace = in_field

    @property
    def config(self) -> Any:
        return self.inner.config

    @config.setter
    def config(self, new_config: Any) -> None:
        self.inner.config = new_config

    def _with(self, **changes: Any) -> FieldLanguageParser:
        """A copy with ``changes`` (the parser is immutable; this runs per character)."""
        new = object.__new__(FieldLanguageParser)
        new.__dict__ = {**self.__dict__, **changes}
        return new

    def add_character(self, new_character: str) -> FieldLanguageParser:
        lang, state = self.language, self.state
        if state is not None and lang is not None:
            if new_character == QUOTE and lang.complete(state):
                inner = self.inner
                for ch in self.body + QUOTE:
                    inner = inner.add_character(ch)
                return self._with(
                    inner=inner,
                    text=self.text + QUOTE,
                    language=None,
                    state=None,
                    body="",
                    closed=True,
                )
            nxt = lang.step(state, new_character)
            if not nxt:
                raise ValueError(f"{new_character!r} continues no sentence after {self.body!r}")
            return self._with(state=nxt, body=self.body + new_character)
        inner = self.inner.add_character(new_character)
        text = self.text + new_character
        if not self.closed and text.endswith(self.opener):
            chosen = self.select(text)
            if chosen is not None:
                return self._with(inner=inner, text=text, language=chosen, state=chosen.start)
        return self._with(inner=inner, text=text)

    def get_allowed_characters(self) -> str:
        lang, state = self.language, self.state
        if state is not None and lang is not None:
            chars = lang.allowed(state)
            return chars + QUOTE if lang.complete(state) else chars
        return self.inner.get_allowed_characters()

    def can_end(self) -> bool:
        return False if self.state is not None else self.inner.can_end()

    def shortcut_key(self) -> Hashable | None:
        return None if self.state is not None else self.inner.shortcut_key()

    def cache_key(self) -> Hashable | None:
        if self.state is not None:
            return ("field_language", id(self.language), self.state)
        return self.inner.cache_key()
