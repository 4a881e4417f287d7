"""The generated reference pages, written at build time by mkdocs-gen-files (``mkdocs.yml``).

- ``cli.md``: every ``trotter`` command and flag, walked from the real argparse parsers
  (``app.cli.build_parser``), each flag's help as ``--help`` shows it, default included.
- ``rest_api.md`` and ``openapi.json``: every route of ``create_app(...).openapi()``, with its
  summary, body fields and answers, and the whole document beside it.
- ``assets/designer.png``: the README's screenshot, so the docs show the same picture.

Run on its own (``uv run python docs/gen/reference.py OUT``) it writes the pages into OUT.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:  # mkdocs runs this file by path, outside the package
    sys.path.insert(0, str(REPO))

from app.cli import DESCRIPTION, build_parser  # noqa: E402

CLI_INTRO = """# Command line

Generated from the `trotter` command's own argparse parsers, so every command and flag here is
one the program has, with the default its `--help` shows. `trotter` alone is `trotter serve`;
`python -m app` works as well as `trotter`. A mistake prints one line on stderr and exits with
code 2. The gait flags are SI units (m, s); see [the conventions](conventions.md).
"""

REST_INTRO = """# REST API

Generated from the API's own OpenAPI document (`create_app(...).openapi()`); the whole document
is [openapi.json](openapi.json), and a running server serves it at `/openapi.json`, with the
interactive docs at `/docs`. `trotter serve` starts the API on 127.0.0.1:8000 (`--api-port`),
in the same process and on the same session as the designer: a change through the API moves
the sliders live. Off loopback every change but the stops needs the token
([the network and tokens](network.md)).

**Errors** have a one-line `detail`: 409 when the link's state forbids the call (not
connected, streaming: stop first, a servo map invalid for that controller, or a refused plan,
with the `frame`, `leg` and `joint` it names), 422 for a malformed request (`detail` is one line
naming each field, `stride_m: Input should be greater than or equal to -0.5`, and `errors` is
pydantic's list, each error located, e.g. at `["body", "joints", "RF_knee", "min_us"]`), 502
when the device fails (the port cannot be opened), 413 for a body over 64 KiB (1 MiB for
`POST /api/robots/import`). A connect that fails keeps the link there was (the new one is opened
first) unless it reopens the same device, and `GET /api/servo-link` reports it in `last_error`.
A bad gait value (PUT or PATCH) changes nothing; an infeasible set is applied, as a slider move
would be, and `GET /api/plan` says why (`feasible`, `problems`); nothing infeasible is ever
sent to a servo.

**Names.** "Robot" is the robot model and the library (`/api/robot/model`, `/api/robots`,
`trotter robot`); the link to the servo controller is the servo link, `/api/servo-link`. Its
first names, `/api/robot`, `/api/robot/connect`, `/upload`, `/stop` and `/relax`, still answer,
with the same rules, for the scripts that use them; they are left out of this table.
"""


def _cell(text: object) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _flag(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    if action.option_strings:
        return ", ".join(
            f"`{formatter._format_action_invocation(action).split(', ')[i]}`"
            for i in range(len(action.option_strings))
        )
    return f"`{action.metavar or action.dest}`"


def _help(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    return _cell(formatter._expand_help(action)) if action.help else ""


def walk_commands(
    parser: argparse.ArgumentParser, words: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """Every command that runs (``("plan",)``, ``("robot", "import")``) and its parser."""
    children = _subcommands(parser)
    if words and (not children or parser.get_default("run") is not None):
        yield words, parser
    for name, child in children.items():
        yield from walk_commands(child, (*words, name))


def cli_markdown() -> str:
    root = build_parser()
    lines = [CLI_INTRO, f"{DESCRIPTION}\n"]
    lines.append("| command | what it does |\n| --- | --- |")
    commands = list(walk_commands(root))
    for words, parser in commands:
        anchor = "-".join(words)
        lines.append(f"| [`trotter {' '.join(words)}`](#{anchor}) | {_cell(parser.description)} |")
    for words, parser in commands:
        lines.append(f"\n## trotter {' '.join(words)} {{#{'-'.join(words)}}}\n")
        lines.append(f"{parser.description}\n")
        usage = " ".join(parser.format_usage().split()).removeprefix("usage: ")
        lines.append(f"```\n{usage}\n```\n")
        formatter = parser._get_formatter()
        for group in parser._action_groups:
            actions = [
                a
                for a in group._group_actions
                if a.help != argparse.SUPPRESS and not isinstance(a, argparse._HelpAction)
                and not isinstance(a, argparse._SubParsersAction)
            ]  # fmt: skip
            if not actions:
                continue
            lines.append(f"**{group.title}**\n\n| flag | meaning |\n| --- | --- |")
            for action in actions:
                lines.append(f"| {_flag(action, formatter)} | {_help(action, formatter)} |")
            lines.append("")
    return "\n".join(lines) + "\n"


def _resolve(schema: dict[str, Any], document: dict[str, Any]) -> dict[str, Any]:
    ref = schema.get("$ref")
    if ref is None:
        return schema
    found: Any = document
    for part in ref.removeprefix("#/").split("/"):
        found = found[part]
    return _resolve(found, document)


def _type(schema: dict[str, Any], document: dict[str, Any]) -> str:
    if "$ref" in schema:
        return schema["$ref"].rsplit("/", 1)[-1]
    if "anyOf" in schema:
        return " or ".join(_type(option, document) for option in schema["anyOf"])
    if "enum" in schema:
        return " \\| ".join(json.dumps(value) for value in schema["enum"])
    if "const" in schema:
        return json.dumps(schema["const"])
    kind = schema.get("type", "any")
    if kind == "array" and "items" in schema:
        return f"array of {_type(schema['items'], document)}"
    return str(kind)


def _body_fields(operation: dict[str, Any], document: dict[str, Any]) -> list[str]:
    content = operation.get("requestBody", {}).get("content", {})
    media = content.get("application/json")
    if media is None:
        return []
    body = _resolve(media.get("schema", {}), document)
    required = set(body.get("required", ()))
    rows = []
    for name, field in body.get("properties", {}).items():
        resolved = _resolve(field, document) if "$ref" in field else field
        default = f" (default: `{json.dumps(field['default'])}`)" if "default" in field else ""
        need = " **required**" if name in required else ""
        text = _cell(field.get("description") or resolved.get("description") or "")
        rows.append(f"| `{name}` | {_cell(_type(field, document))}{need} | {text}{default} |")
    return rows


def rest_markdown(document: dict[str, Any]) -> str:
    lines = [REST_INTRO, "| method | path | summary |\n| --- | --- | --- |"]
    operations = [
        (method.upper(), path, operation)
        for path, item in document["paths"].items()
        for method, operation in item.items()
    ]
    for method, path, operation in operations:
        anchor = f"{method}-{path}".lower().replace("/", "-").replace(".", "-").strip("-")
        summary = _cell(operation.get("summary", ""))
        lines.append(f"| {method} | [`{path}`](#{anchor}) | {summary} |")
    lines.append(
        "| WS | `/api/drive/ws` | the drive's WebSocket (see [driving](driving.md)): send the "
        '`PUT /api/drive` body, or `{"type": "start"}`, `"stop"` or `"ping"`; receive the status '
        "after each message and at 10 Hz while driving |"
    )
    lines.append(
        "| GET | `/drive` | the drive page: keys, gamepad, sliders ([driving](driving.md)) |"
    )
    for method, path, operation in operations:
        anchor = f"{method}-{path}".lower().replace("/", "-").replace(".", "-").strip("-")
        lines.append(f"\n## {method} `{path}` {{#{anchor}}}\n")
        lines.append(f"{operation.get('summary', '')}.\n")
        if operation.get("description"):
            lines.append(f"{operation['description']}\n")
        parameters = operation.get("parameters", [])
        if parameters:
            lines.append("| parameter | in | type | meaning |\n| --- | --- | --- | --- |")
            for p in parameters:
                kind = _cell(_type(p.get("schema", {}), document))
                text = _cell(p.get("description", ""))
                lines.append(f"| `{p['name']}` | {p['in']} | {kind} | {text} |")
            lines.append("")
        fields = _body_fields(operation, document)
        if fields:
            lines.append("| body field | type | meaning |\n| --- | --- | --- |")
            lines.extend(fields)
            lines.append("")
        answers = operation.get("responses", {})
        if answers:
            lines.append(
                "Answers: "
                + "; ".join(
                    f"**{code}** {_cell(answer.get('description', ''))}"
                    for code, answer in answers.items()
                )
                + ".\n"
            )
    return "\n".join(lines) + "\n"


def openapi_document() -> dict[str, Any]:
    from app.api import ApiSettings, create_app
    from app.runtime.session import Session

    return create_app(Session(), ApiSettings()).openapi()


def write_pages(open_file: Callable[..., Any]) -> None:
    """Write the generated pages with ``open_file(name, mode)`` (mkdocs-gen-files' ``open``)."""
    document = openapi_document()
    with open_file("cli.md", "w") as out:
        out.write(cli_markdown())
    with open_file("rest_api.md", "w") as out:
        out.write(rest_markdown(document))
    with open_file("openapi.json", "w") as out:
        json.dump(document, out, indent=1)
    with open_file("assets/designer.png", "wb") as out:
        out.write((REPO / "static" / "designer.png").read_bytes())


def _write_into(folder: Path) -> None:
    def open_file(name: str, mode: str) -> Any:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        return open(folder / name, mode, encoding=None if "b" in mode else "utf-8")

    write_pages(open_file)


if __name__ == "__main__":  # by hand: uv run python docs/gen/reference.py OUT
    _write_into(Path(sys.argv[1]))
else:  # mkdocs-gen-files runs this file with runpy.run_path
    import mkdocs_gen_files

    write_pages(mkdocs_gen_files.open)
