"""MkDocs hook (mkdocs.yml ``hooks``): fills docs/reference.md's markers with tables
generated from the code at build time, so that they cannot drift from it:

* ``<!-- terl:config-fields -->``: every config field (:func:`terl.config.field_docs`,
  the text of ``terl run --help``);
* ``<!-- terl:presets -->``: the fields each preset sets (``terl.config.PRESETS``);
* ``<!-- terl:protocols -->``: the experiments (``terl.experiments.protocols.PROTOCOLS``);
* ``<!-- terl:cli -->``: every command of ``terl`` with its arguments and options.
"""

from __future__ import annotations


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _config_fields() -> str:
    from terl.config import field_docs

    rows = ["| field | default | meaning |", "|---|---|---|"]
    rows += [
        f"| `{key}` | `{_cell(default)}` | {_cell(doc)} |" for key, default, doc in field_docs()
    ]
    return "\n".join(rows)


def _presets() -> str:
    from terl.config import PRESETS

    names = list(PRESETS)
    rows = [
        "| field | " + " | ".join(f"`{n}`" for n in names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for key in PRESETS[names[0]]:
        rows.append(
            f"| `agent.{key}` | " + " | ".join(f"`{PRESETS[n][key]!r}`" for n in names) + " |"
        )
    return "\n".join(rows)


def _protocols() -> str:
    from terl.experiments.protocols import PROTOCOLS

    rows = [
        "| experiment | tasks and trials | models | E | paper | protocol's own fields |",
        "|---|---|---|---|---|---|",
    ]
    for p in PROTOCOLS.values():
        tasks = (
            " → ".join(f"{t} {n}" for t, n in zip(p.tasks, p.trials_per_task))
            if p.schedule == "sequential"
            else f"{', '.join(p.tasks)}: {p.trials_per_task[0]} interleaved"
        )
        own = ", ".join(f"`{o}`" for o in p.overrides) or "—"
        rows.append(
            f"| `{p.name}` | {tasks} | {', '.join(p.models)} | {p.n_experts} | "
            f"{p.figures} | {own} |"
        )
    return "\n".join(rows)


def _cli() -> str:
    import click

    from terl.cli import main

    parts = []
    for name, command in sorted(main.commands.items()):
        ctx = click.Context(command, info_name=f"terl {name}")
        usage = " ".join(command.collect_usage_pieces(ctx))
        summary = (command.help or "").strip().split("\n\n")[0].replace("\n", " ")
        parts += [
            f"### `terl {name}`",
            "",
            _cell(summary),
            "",
            f"`terl {name} {usage}`",
            "",
            "| argument or option | meaning |",
            "|---|---|",
        ]
        for param in command.params:
            if isinstance(param, click.Argument):
                choices = getattr(param.type, "choices", None)
                what = f"one of {', '.join(choices)}" if choices else ""
                parts.append(f"| `{param.human_readable_name}` | {what} |")
            else:
                record = param.get_help_record(ctx)
                if record:
                    parts.append(f"| `{_cell(record[0])}` | {_cell(record[1])} |")
        parts.append("")
    return "\n".join(parts)


MARKERS = {
    "<!-- terl:config-fields -->": _config_fields,
    "<!-- terl:presets -->": _presets,
    "<!-- terl:protocols -->": _protocols,
    "<!-- terl:cli -->": _cli,
}


def on_page_markdown(markdown: str, **kwargs) -> str:
    for marker, table in MARKERS.items():
        if marker in markdown:
            markdown = markdown.replace(marker, table())
    return markdown
