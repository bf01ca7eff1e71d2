"""Loading experiment plans from YAML with one clear error message per bad plan.

:func:`load_plan` turns any problem (missing file, YAML syntax, schema violations) into one
:class:`hoexp.errors.PlanError` whose message names the file, each bad field, its value and
what is allowed.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import yaml
from pydantic import ValidationError

from hoexp.errors import PlanError
from hoexp.plan.names import SAFE_NAME
from hoexp.plan.schema import Plan


def _format_loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("function-after", "function-before") or str(part).startswith(("function-", "list[", "dict[")):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _lookup(data, loc: tuple):
    node = data
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def format_validation_error(source: str, err: ValidationError, data) -> str:
    """One message naming the file, each bad field, its value and what is allowed."""
    lines = []
    for item in err.errors(include_url=False):
        loc = tuple(item.get("loc", ()))
        field = _format_loc(loc)
        msg = item.get("msg", "invalid")
        msg = msg.removeprefix("Value error, ")
        if item.get("type") == "extra_forbidden":
            lines.append(f"{field}: unknown field (not part of the plan schema; check its spelling)")
            continue
        if item.get("type") == "missing":
            lines.append(f"{field}: required field is missing")
            continue
        value = _lookup(data, loc)
        shown = "" if loc == () or value is None and "input" not in item else f" = {item.get('input', value)!r}"
        lines.append(f"{field}{shown}: {msg}")
    head = f"{source}: invalid experiment plan"
    return head + ("\n  " + "\n  ".join(lines) if lines else "")


MAX_PLAN_BYTES = 1 << 20
"""Largest plan file read (the paper's plan is about 5 kB)."""
MAX_YAML_DEPTH = 32
"""Deepest nesting of YAML collections in a plan (the schema needs 5)."""
MAX_YAML_NODES = 100_000
"""Most YAML nodes after aliases are expanded (the paper's plan has about 900)."""


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with limits on nesting and on the size aliases expand to.

    An alias bomb (each level a list of aliases to the one before) is small as text and as a
    node graph but grows exponentially when walked; :meth:`compose_document` counts the nodes
    it would expand to, with each shared node counted once per use, and refuses past
    :data:`MAX_YAML_NODES`. Nesting deeper than :data:`MAX_YAML_DEPTH` is refused while
    composing, before the recursive composer can run out of stack.
    """

    _depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                mark = self.peek_event().start_mark
                raise yaml.YAMLError(f"nested deeper than {MAX_YAML_DEPTH} levels at line {mark.line + 1}")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self):
        node = super().compose_document()
        sizes: dict[int, int] = {}

        def expanded(n) -> int:
            if id(n) in sizes:
                return sizes[id(n)]
            sizes[id(n)] = 1  # a cycle counts once
            if isinstance(n, yaml.SequenceNode):
                total = 1 + sum(expanded(c) for c in n.value)
            elif isinstance(n, yaml.MappingNode):
                total = 1 + sum(expanded(k) + expanded(v) for k, v in n.value)
            else:
                total = 1
            sizes[id(n)] = total
            if total > MAX_YAML_NODES:
                raise yaml.YAMLError(f"expands to more than {MAX_YAML_NODES:,} values (an alias bomb?)")
            return total

        if node is not None:
            expanded(node)
        return node


def parse_plan(text: str, source: str = "<plan>", default_name: str | None = None) -> Plan:
    """Parse and validate a plan from YAML text; raises :class:`PlanError` with one clear message.

    The text may be at most :data:`MAX_PLAN_BYTES` long, nest at most :data:`MAX_YAML_DEPTH`
    levels and expand (aliases included) to at most :data:`MAX_YAML_NODES` values.
    """
    if len(text) > MAX_PLAN_BYTES:
        raise PlanError(f"{source}: {len(text):,} characters is too long for a plan (at most {MAX_PLAN_BYTES:,})")
    try:
        data = yaml.load(text, Loader=_BoundedLoader)  # noqa: S506  (a SafeLoader subclass)
    except RecursionError:
        raise PlanError(f"{source}: not valid YAML: nested too deeply") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise PlanError(f"{source}: not valid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        raise PlanError(
            f"{source}: a plan must be a YAML mapping of fields (name, conditions, forcing, ...), "
            f"got {type(data).__name__}"
        )
    if "name" not in data and default_name is not None:
        data = {"name": default_name, **data}
    try:
        return Plan.model_validate(data)
    except ValidationError as err:
        raise PlanError(format_validation_error(source, err, data)) from None


def load_plan(path: str | Path) -> Plan:
    """Load and validate a plan file (YAML). The plan name defaults to the file stem.

    Raises
    ------
    PlanError
        If the file is missing, unreadable, not YAML, or does not validate.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanError(f"{path}: plan file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"{path}: cannot read plan file ({exc})") from None
    return parse_plan(text, source=str(path), default_name=path.stem)


def plan_sha256(path: str | Path) -> str:
    """SHA-256 of the plan file's bytes, recorded with every run."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _shipped_plans_dir() -> Path:
    """Folder of the plans shipped with hoexp.

    An installed wheel holds them as the package data ``hoexp/experiment_plans/``; a source
    tree (editable install, or ``PYTHONPATH=.``) has them in ``experiment_plans/`` beside the
    package.
    """
    package = Path(__file__).resolve().parents[1]
    installed = package / "experiment_plans"
    return installed if installed.is_dir() else package.parent / "experiment_plans"


PLANS_DIR = _shipped_plans_dir()
"""The folder of the shipped plans (installed with the package)."""


def shipped_plans() -> dict[str, Path]:
    """The shipped plans by name (``smoke``, ``roggenkamper2016_yaw``), sorted."""
    return {p.stem: p for p in sorted(PLANS_DIR.glob("*.yaml")) if SAFE_NAME.match(p.stem)}


def resolve_plan_path(plan: str | Path) -> Path:
    """A plan argument as a path: an existing file, or the name of a shipped plan (``smoke``)."""
    path = Path(plan)
    if path.is_file():
        return path
    shipped = shipped_plans()
    if str(plan) in shipped:
        return shipped[str(plan)]
    if path.exists():
        raise PlanError(f"{plan}: not a plan file (it is a folder or a special file; give a YAML file)")
    raise PlanError(
        f"{plan}: no such plan file; give a path to a YAML plan or the name of a shipped plan: " + ", ".join(shipped)
    )
