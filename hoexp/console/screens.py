"""The console's dialogs (Textual): a reason or note line, a yes/no question, and the subject's
details form.

Each dialog returns its value when Enter is pressed in its last field and None on Escape
(:class:`ConfirmScreen`: True on ``y``, False on ``n`` or Escape).
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Label

DIALOG_CSS = """
ModalScreen { align: center middle; }
#dialog { width: 80; height: auto; border: thick $accent; padding: 1 2; background: $surface; }
#dialog Label { margin-top: 1; }
"""


class LineScreen(ModalScreen):
    """One line of text (a reason, a note). Enter: done; Escape: cancel."""

    DEFAULT_CSS = DIALOG_CSS
    BINDINGS = [Binding("escape", "cancel", "cancel")]

    def __init__(self, title: str, placeholder: str = "", value: str = ""):
        super().__init__()
        self.title_text, self.placeholder, self.value = title, placeholder, value

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label(self.title_text)
            yield Input(value=self.value, placeholder=self.placeholder, id="line")

    def on_mount(self) -> None:
        self.query_one("#line", Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value)

    def action_cancel(self) -> None:
        self.dismiss(None)


class ConfirmScreen(ModalScreen):
    """A yes/no question: ``y`` True; ``n`` or Escape False."""

    DEFAULT_CSS = DIALOG_CSS
    BINDINGS = [
        Binding("y", "answer(True)", "yes"),
        Binding("n", "answer(False)", "no"),
        Binding("escape", "answer(False)"),
    ]

    def __init__(self, question: str):
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label(self.question)
            yield Label("y: yes, n or Escape: no")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


DETAIL_FIELDS = (
    ("age", "age, years"),
    ("handedness", "handedness: left, right or ambidextrous"),
    ("experience", "experience (e.g. flight hours, simulator or game experience)"),
)


class DetailsScreen(ModalScreen):
    """The subject's details: age, handedness, experience, other ``key=value; ...`` fields and notes.
    Enter in a field moves on; Enter in the notes saves; Escape cancels."""

    DEFAULT_CSS = DIALOG_CSS
    BINDINGS = [Binding("escape", "cancel", "cancel")]

    def __init__(self, details: dict):
        super().__init__()
        self.details = details

    def compose(self) -> ComposeResult:
        fields = dict(self.details.get("fields", {}))
        with Vertical(id="dialog"):
            yield Label("subject details (saved in subject.json; Enter: next field, Enter in notes: save)")
            for name, label in DETAIL_FIELDS:
                yield Label(label)
                yield Input(value=fields.pop(name, ""), id=f"f_{name}")
            yield Label("other fields: key=value; key=value")
            yield Input(value="; ".join(f"{k}={v}" for k, v in fields.items()), id="f_other")
            yield Label("notes")
            yield Input(value=self.details.get("notes", ""), id="f_notes")

    def on_mount(self) -> None:
        self.query_one("#f_age", Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id != "f_notes":
            self.focus_next()
            return
        fields = {name: self.query_one(f"#f_{name}", Input).value for name, _ in DETAIL_FIELDS}
        for part in self.query_one("#f_other", Input).value.split(";"):
            if part.strip():
                k, _, v = part.partition("=")
                fields[k.strip()] = v.strip()
        self.dismiss({"fields": fields, "notes": self.query_one("#f_notes", Input).value})

    def action_cancel(self) -> None:
        self.dismiss(None)
